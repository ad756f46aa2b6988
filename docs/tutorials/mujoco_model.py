"""A MuJoCo model as the plant: ``plant.model = "mujoco"``, then the learned controller in
MuJoCo's own ``mj_step`` loop.

ptirl's MuJoCo plant (:class:`ptirl.plants.mjcf.MujocoPlant`, ``pip install "ptirl[mujoco]"``)
loads an MJCF file and evaluates every ``ẋ`` of the data protocol and of the run by MuJoCo's
``mj_forward``; the learner gets ``g(x) = [0; M(q)⁻¹Bᵀ]`` from MuJoCo's mass matrix and never
a drift. Here:

1. the shipped MJCF arm is the paper's arm: MuJoCo's dynamics against ptirl's closed form;
2. your own model: the arm carrying a 0.4 kg payload at its tip, a plant ptirl has no
   formula for, learned with the paper's protocol (``ptirl run`` on a scenario naming the file);
3. the learned controller then drives MuJoCo's own integrator (``mj_step``, RK4) sample by
   sample from Python, with ``g`` and ``k`` passed as numbers, as a hardware loop would.

Run it::

    python docs/tutorials/mujoco_model.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import jax
import mujoco
import numpy as np

from ptirl import BUILTIN, MujocoPlant, TwoLinkManipulator, prepare_scenario, run_prepared
from ptirl.experiments.scenario import updated

# 1. The shipped model is ptirl's arm: the same ODE, evaluated by MuJoCo.
arm, ref = MujocoPlant(), TwoLinkManipulator()
rng = np.random.default_rng(0)
X = rng.uniform(-2.0, 2.0, (256, 4))
U, A, D = (rng.normal(scale=3.0, size=(256, 2)) for _ in range(3))
gap = np.max(np.abs(jax.vmap(arm.dynamics)(X, U, A, D) - jax.vmap(ref.dynamics)(X, U, A, D)))
print(f"1. shipped MJCF arm ({Path(arm.path).name}) against TwoLinkManipulator on 256 states:")
print(f"   max |ẋ_MuJoCo − ẋ_ptirl| = {gap:.1e}")

# 2. Your own model: the shipped file with a payload body at the tip of the second link.
payload = """
        <body name="payload" pos="0 0 -1">
          <inertial pos="0 0 0" mass="0.4" diaginertia="0.002 0.002 0.002"/>
        </body>
      </body>
    </body>
  </worldbody>"""
shipped = Path(arm.path).read_text(encoding="utf-8")
text = shipped.replace("\n      </body>\n    </body>\n  </worldbody>", payload, 1)
assert text != shipped, "the shipped file's layout changed: place the payload body by hand"
folder = Path(tempfile.mkdtemp(prefix="ptirl-mujoco-"))
(folder / "arm_payload.xml").write_text(text, encoding="utf-8")

scenario = updated(
    BUILTIN["paper-tp2.2"],
    {
        "name": "arm-with-payload",
        "plant": {"model": "mujoco", "params": {"file": str(folder / "arm_payload.xml")}},
        "simulation": {"horizon": 6.0},
    },
)
t0 = time.perf_counter()
prep = prepare_scenario(scenario)
result = run_prepared(prep)
m = result.metrics
print(f"2. {scenario.name}: the paper's protocol on MuJoCo in {time.perf_counter() - t0:.0f} s;")
print(
    f"   {prep.data_time:.0f} s of plant time before t = 0; status {result.status};",
    f"‖x(T_p)‖ = {m['state_norm_at_deadline']:.3f}, max |u| = {m['max_abs_u']:.6g}",
    f"(ū = {scenario.game.u_bar[0]:g}), ‖x(6 s)‖ = {m['final_state_norm']:.2g}",
)
print("   learned weights", np.round(result.trajectory.weights[-1], 2).tolist())

# 3. The same controller in MuJoCo's own loop: mj_step (RK4) at the sample time, the input
#    held over each sample, g and k from MuJoCo's mass matrix as numbers.
plant = prep.plant
dt = scenario.simulation.dt
model = mujoco.MjModel.from_xml_path(plant.path)
model.opt.timestep, model.opt.integrator = dt, mujoco.mjtIntegrator.mjINT_RK4
model.opt.disableflags = plant.model.opt.disableflags  # the plant's: no constraints, clamps
data = mujoco.MjData(model)
x0 = np.asarray(scenario.simulation.x0)
data.qpos[:], data.qvel[:] = plant.q_eq + x0[:2], x0[2:]
flat = prep.controller.flat_step(prep.controller.init(prep.weights, prep.stack))
signals = jax.jit(lambda t: prep.attack(t) + prep.disturbance(t))  # a + d, both torques
z = flat.z0
n = round(scenario.simulation.horizon / dt)
xs = np.empty((n + 1, 4))
g0 = plant.host_input_map(x0)
jax.block_until_ready((flat.step(z, 0.0, x0, g0, g0), signals(0.0)))  # compiled, not timed
t0 = time.perf_counter()
for j in range(n):
    t = j * dt
    x = np.concatenate([data.qpos - plant.q_eq, data.qvel])
    xs[j] = x
    g = plant.host_input_map(x)
    z, u = flat.step(z, t, x, g, g)  # k = g: the torque disturbance enters like u
    # the paper's attack and disturbance, held over the sample like the input
    data.ctrl[:] = np.asarray(u) + np.asarray(signals(t))
    mujoco.mj_step(model, data)
xs[n] = np.concatenate([data.qpos - plant.q_eq, data.qvel])
loop = (time.perf_counter() - t0) / n
k_p = round(2.2 / dt)
print(f"3. mj_step loop, {n} samples, {loop * 1e6:.0f} µs a sample (controller + MuJoCo):")
print(
    f"   ‖x(T_p)‖ = {np.linalg.norm(xs[k_p]):.3f} (ptirl's run: {m['state_norm_at_deadline']:.3f};",
    "the signals are held per sample here, at RK4's stage times there),",
    f"‖x(6 s)‖ = {np.linalg.norm(xs[-1]):.2g}",
)
