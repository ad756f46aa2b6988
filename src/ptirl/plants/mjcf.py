"""A MuJoCo model as a plant: ``ẋ = f(x) + g(x)(u + a) + k(x) d`` evaluated by MuJoCo.

The state is ``x = (q − q_eq, q̇)`` (hinge and slide joints, ``nq = nv``), the input ``u`` is
the actuators' controls (one per degree of freedom), and every evaluation of the dynamics is
one ``mujoco.mj_forward`` on the host, called from compiled code by ``jax.pure_callback``:
MuJoCo's mass matrix, bias and passive forces, actuator transmission and gains. ptirl's RK4
(:func:`ptirl.simulate.rk4_step`) integrates those rates; with the inputs held over a step it
is MuJoCo's own RK4 integrator (tested against ``mujoco.mj_step``). With ``integrator =
"mujoco"`` the plant is measured instead (:class:`ptirl.plants.host.MeasuredPlant`'s
protocol): each sample is ``mj_step`` with the model's own integrator. The drift stays inside
MuJoCo: the learner receives only ``g`` and ``k``, as numbers from MuJoCo's factorised mass
matrix.

The plant is the model's smooth dynamics: constraints (contacts, joint limits, equality
constraints) and the clamping of controls to ``ctrlrange`` are switched off, because
``eq:plant`` is control-affine. Needs ``pip install "ptirl[mujoco]"``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import threading
from collections.abc import Iterator
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, Literal, final

import numpy as np
from numpy.typing import ArrayLike

import ptirl._jax  # noqa: F401
from ptirl.plants.base import ControlAffinePlant
from ptirl.plants.host import host_call, rows

# isort: split
import jax
import jax.numpy as jnp

__all__ = ["SHIPPED_ARM", "MujocoPlant", "mjcf_digest"]

#: The shipped MJCF model of the paper's two-link arm (:class:`TwoLinkManipulator`'s defaults).
SHIPPED_ARM = "two_link_arm.xml"

_INSTALL = 'MuJoCo is not installed; pip install "ptirl[mujoco]"'

#: MuJoCo's ``mjMAXVAL``: ``mj_step`` treats a state or control beyond it as diverged.
_HUGE = 1e10


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError:
        raise ImportError(_INSTALL) from None
    return mujoco


@contextlib.contextmanager
def _quiet(mujoco: Any) -> Iterator[None]:
    """MuJoCo's warnings dropped for the block (instead of printed and written to
    MUJOCO_LOG.TXT in the working directory): the caller reads the warning counters."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def _resolve(file: str | None) -> Path:
    if file is None:
        return Path(str(resources.files("ptirl.plants") / "assets" / SHIPPED_ARM))
    path = Path(file).expanduser()
    if not path.is_file():
        raise ValueError(f"MJCF file {file!r}: no such file")
    return path


def mjcf_digest(file: str | None) -> str:
    """SHA-256 of the MJCF file (``None``: the shipped arm), for cache keys; files the model
    includes are not hashed."""
    return hashlib.sha256(_resolve(file).read_bytes()).hexdigest()


def _load(path: Path) -> Any:
    mujoco = _mujoco()
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except Exception as exc:  # MuJoCo's parser and compiler raise ValueError with a message
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise ValueError(f"MJCF file {str(path)!r} does not load: {text}") from None
    return model


def _check_model(model: Any, name: str) -> None:
    mujoco = _mujoco()
    joints = mujoco.mjtJoint
    allowed = (int(joints.mjJNT_HINGE), int(joints.mjJNT_SLIDE))
    bad = [int(t) for t in model.jnt_type if int(t) not in allowed]
    if bad or model.nq != model.nv:
        raise ValueError(
            f"MJCF model {name!r} has free or ball joints (nq = {model.nq}, nv = {model.nv}); "
            "allowed: hinge and slide joints only, so that x = (q − q_eq, q̇)"
        )
    if model.nv == 0:
        raise ValueError(f"MJCF model {name!r} has no degrees of freedom")
    if model.nu == 0:
        raise ValueError(
            f"MJCF model {name!r} has no actuators; allowed: one per degree of freedom"
        )
    if model.nu != model.nv:
        raise ValueError(
            f"MJCF model {name!r} maps {model.nu} actuators to {model.nv} degrees of freedom; "
            "allowed: a square mapping, one actuator per degree of freedom"
        )
    if model.na:
        raise ValueError(
            f"MJCF model {name!r} has actuator activation states (na = {model.na}); "
            "allowed: actuators without dynamics (dyntype none), so that x = (q − q_eq, q̇)"
        )
    if np.any(model.actuator_forcelimited) or np.any(model.jnt_actfrclimited):
        raise ValueError(
            f"MJCF model {name!r} limits actuator forces (forcerange or actuatorfrcrange); "
            "allowed: no force limits, so that the force is affine in the control (ptirl "
            "bounds |u| < ū itself)"
        )
    fixed = int(mujoco.mjtGain.mjGAIN_FIXED)
    for i in range(model.nu):
        if int(model.actuator_gaintype[i]) != fixed:
            label = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or str(i)
            raise ValueError(
                f"MJCF model {name!r}: actuator {label!r} has a gain that is not fixed; "
                "allowed: gaintype fixed, so that the force is affine in the control"
            )


@final
@dataclasses.dataclass(frozen=True, eq=False)
class MujocoPlant(ControlAffinePlant):
    """A plant whose dynamics MuJoCo evaluates, loaded from an MJCF file.

    ``x = (q − q_eq, q̇)`` with ``n = 2 nv``; ``g(x) = [0; M(q)⁻¹ Bᵀ]`` with ``B`` the
    actuators' moment arms times their fixed gains (``nu = nv``, square); ``k(x) = g(x)``
    (``disturbance = "actuators"``: ``d`` is added to the controls) or ``[0; M(q)⁻¹]``
    (``"joints"``: ``d`` is a generalised force, ``s = nv``). The drift ``f(x)`` is MuJoCo's
    ``qacc`` at zero controls (gravity, Coriolis, passive and bias forces), which must vanish
    at the origin: ``q_eq`` must be an equilibrium.

    Parameters
    ----------
    file : str or None
        The MJCF file; ``None``: the shipped model of the paper's arm (:data:`SHIPPED_ARM`).
    equilibrium : sequence of float or None
        ``q_eq`` (length ``nq``); ``None``: the keyframe's ``qpos`` if ``keyframe`` is set,
        else the model's ``qpos0``.
    keyframe : str or None
        Name of a keyframe whose ``qpos`` is ``q_eq``.
    disturbance : "actuators" or "joints"
        How ``d`` enters (above).
    integrator : "rk4" or "mujoco"
        ``"rk4"``: ptirl's RK4 integrates MuJoCo's rates (one ``mj_forward`` per stage, the
        signals at the stage times, as for ptirl's own plants). ``"mujoco"``: the plant is
        :attr:`sampled`, each sample measured by MuJoCo's own integrator (``mj_step`` with the
        model's ``integrator`` option, ``⌈dt / timestep⌉`` steps per sample), the signals
        held over the sample.

    Examples
    --------
    The shipped arm hangs at rest at the origin, and its ``g`` is ``[0; M(q)⁻¹]``:

    >>> import numpy as np
    >>> arm = MujocoPlant()
    >>> np.asarray(arm.drift(np.zeros(4))).tolist()
    [0.0, 0.0, 0.0, 0.0]
    >>> M = np.array([[3.4, 1.15], [1.15, 0.8]])  # M(0) of the paper's arm
    >>> bool(np.allclose(np.asarray(arm.input_map(np.zeros(4)))[2:], np.linalg.inv(M)))
    True
    """

    file: str | None = None
    equilibrium: tuple[float, ...] | None = None
    keyframe: str | None = None
    disturbance: Literal["actuators", "joints"] = "actuators"
    integrator: Literal["rk4", "mujoco"] = "rk4"
    n_state: int = dataclasses.field(default=0, init=False, repr=False)
    n_input: int = dataclasses.field(default=0, init=False, repr=False)
    n_disturbance: int = dataclasses.field(default=0, init=False, repr=False)
    path: str = dataclasses.field(init=False, repr=False)
    _model: Any = dataclasses.field(init=False, repr=False)
    _mjdata: Any = dataclasses.field(init=False, repr=False)
    _lock: Any = dataclasses.field(init=False, repr=False)
    _q_eq: np.ndarray = dataclasses.field(init=False, repr=False)
    _gain: np.ndarray = dataclasses.field(init=False, repr=False)
    #: :func:`ptirl.simulate.plant_rhs` calls :meth:`dynamics` (one ``mj_forward``) per stage.
    fused_dynamics: ClassVar[bool] = True
    differentiable: ClassVar[bool] = False

    def __post_init__(self) -> None:
        if self.disturbance not in ("actuators", "joints"):
            raise ValueError(
                f"disturbance = {self.disturbance!r}; allowed: 'actuators' or 'joints'"
            )
        if self.integrator not in ("rk4", "mujoco"):
            raise ValueError(f"integrator = {self.integrator!r}; allowed: 'rk4' or 'mujoco'")
        path = _resolve(self.file)
        model = _load(path)
        _check_model(model, path.name)
        mujoco = _mujoco()
        flags = mujoco.mjtDisableBit
        model.opt.disableflags |= int(flags.mjDSBL_CONSTRAINT) | int(flags.mjDSBL_CLAMPCTRL)
        q_eq = self._equilibrium(model, path.name)
        nv, nu = int(model.nv), int(model.nu)
        s = nu if self.disturbance == "actuators" else nv
        for key, val in (("n_state", 2 * nv), ("n_input", nu), ("n_disturbance", s)):
            object.__setattr__(self, key, val)
        object.__setattr__(self, "_model", model)
        object.__setattr__(self, "_q_eq", q_eq)
        # One MjData for every call, behind a lock: XLA may run callbacks from several of its
        # threads, and MuJoCo releases the GIL inside mj_forward.
        object.__setattr__(self, "_mjdata", mujoco.MjData(model))
        object.__setattr__(self, "_lock", threading.Lock())
        object.__setattr__(self, "path", str(path))
        gain = np.asarray(model.actuator_gainprm[:, 0], dtype=np.float64)
        object.__setattr__(self, "_gain", gain)
        G = np.asarray(self.host_input_map(np.zeros(2 * nv)))
        if np.linalg.matrix_rank(G[nv:]) < nu:
            raise ValueError(
                f"MJCF model {path.name!r}: the actuators' moment arms are singular at q_eq; "
                "allowed: an invertible square mapping"
            )
        f0 = self.host_dynamics(np.zeros(2 * nv), np.zeros(nu), np.zeros(s))
        if np.max(np.abs(f0)) > 1e-12:
            raise ValueError(
                f"MJCF model {path.name!r}: f(0) = {f0.tolist()} at q_eq = {q_eq.tolist()}; "
                "allowed: f(0) = 0 (set equilibrium or keyframe to a rest position)"
            )

    def _equilibrium(self, model: Any, name: str) -> np.ndarray:
        mujoco = _mujoco()
        if self.equilibrium is not None and self.keyframe is not None:
            raise ValueError("set equilibrium or keyframe, not both")
        if self.keyframe is not None:
            key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, self.keyframe)
            if key < 0:
                raise ValueError(f"MJCF model {name!r} has no keyframe {self.keyframe!r}")
            return np.array(model.key_qpos[key], dtype=np.float64)
        if self.equilibrium is None:
            return np.array(model.qpos0, dtype=np.float64)
        object.__setattr__(self, "equilibrium", tuple(self.equilibrium))  # a TOML list too
        q = np.asarray(self.equilibrium, dtype=np.float64)
        if q.shape != (model.nq,) or not np.all(np.isfinite(q)):
            raise ValueError(
                f"equilibrium = {list(self.equilibrium)!r}; allowed: {model.nq} finite numbers"
            )
        return q

    @property
    def model(self) -> Any:
        """The ``mujoco.MjModel`` (constraints and control clamping switched off)."""
        return self._model

    @property
    def q_eq(self) -> np.ndarray:
        """The joint positions at the origin ``x = 0``."""
        return np.array(self._q_eq)

    def _set(self, x: np.ndarray, v: np.ndarray, d: np.ndarray) -> Any:
        """The shared ``MjData`` at state ``x`` with controls ``v`` and the disturbance ``d``
        (added to the controls, or as generalised forces: ``disturbance``); under the lock."""
        nv = self.model.nv
        data = self._mjdata
        data.qpos[:] = self._q_eq + x[:nv]
        data.qvel[:] = x[nv:]
        joints = self.disturbance == "joints"
        data.ctrl[:] = v if joints else v + d
        data.qfrc_applied[:] = d if joints else 0.0
        return data

    @property
    def sampled(self) -> bool:
        """``integrator = "mujoco"``: each sample is measured by ``mj_step``."""
        return self.integrator == "mujoco"

    def _dims(self) -> tuple[int, int, int]:
        return self.n_state, self.n_input, self.n_disturbance

    def host_sample(self, x: ArrayLike, v: ArrayLike, d: ArrayLike, dt: float) -> np.ndarray:
        """The state after one sample by MuJoCo's own integrator (the model's ``integrator``
        option): ``⌈dt / timestep⌉`` calls of ``mj_step`` of ``dt / ⌈dt / timestep⌉`` each,
        ``v`` and ``d`` held; over leading batch axes as :meth:`host_dynamics`."""
        mujoco = _mujoco()
        model, nv = self.model, self.model.nv
        steps = max(1, math.ceil(dt / model.opt.timestep - 1e-9))
        warnings = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC", "mjWARN_BADCTRL")
        bad = [int(getattr(mujoco.mjtWarning, w)) for w in warnings]

        def one(x: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
            # mj_step resets a state it finds non-finite or beyond 1e10 (and says so in
            # MUJOCO_LOG.TXT): a diverged sample must stay non-finite for ptirl to see it
            if not all(np.all(np.abs(r) < _HUGE) for r in (x, v, d)):
                return np.full(x.shape, np.nan)
            data = self._set(x, v, d)
            data.time = 0.0
            for w in bad:
                data.warning[w].number = 0
            for _ in range(steps):
                mujoco.mj_step(model, data)
            if any(data.warning[w].number for w in bad):
                return np.full(x.shape, np.nan)
            return np.concatenate([data.qpos - self._q_eq, data.qvel[:nv]])

        with self._lock, _quiet(mujoco):
            timestep, model.opt.timestep = model.opt.timestep, dt / steps
            try:
                return rows(one, self._dims(), (self.n_state,), x, v, d)
            finally:
                model.opt.timestep = timestep

    def sample(self, x: jax.Array, v: jax.Array, d: jax.Array, dt: float) -> jax.Array:
        """One sample by ``mj_step`` from traced code (``integrator = "mujoco"``)."""
        if not self.sampled:
            raise NotImplementedError('MujocoPlant.sample needs integrator = "mujoco"')
        args = (jnp.asarray(a, dtype=jnp.float64) for a in (x, v, d))
        return host_call(lambda x, v, d: self.host_sample(x, v, d, dt), (self.n_state,), *args)

    def host_dynamics(self, x: ArrayLike, v: ArrayLike, d: ArrayLike) -> np.ndarray:
        """``f(x) + g(x) v + k(x) d`` by ``mj_forward`` on the host, over leading batch axes:
        ``x`` (..., n), ``v`` (..., m), ``d`` (..., s) broadcast together."""
        mujoco, nv = _mujoco(), self.model.nv

        def one(x: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
            data = self._set(x, v, d)
            mujoco.mj_forward(self.model, data)
            return np.concatenate([x[nv:], data.qacc])

        with self._lock:
            return rows(one, self._dims(), (self.n_state,), x, v, d)

    def _host_maps(self, x: ArrayLike, which: str) -> np.ndarray:
        """``g`` (``which = "input"``) or ``k`` at the rows of ``x``: ``[0; M⁻¹ rhs]`` with
        ``rhs`` the moment arms times the gains (actuated), or ``I`` (``"joints"``)."""
        mujoco = _mujoco()
        n, nv, nu = self.n_state, self.model.nv, self.model.nu
        cols = nu if which == "input" else self.n_disturbance
        actuated = which == "input" or self.disturbance == "actuators"
        moment, solved = np.zeros((nu, nv)), np.zeros((cols, nv))
        zeros = (np.zeros(nu), np.zeros(self.n_disturbance))

        def one(x: np.ndarray) -> np.ndarray:
            data = self._set(x, *zeros)
            mujoco.mj_forward(self.model, data)
            if actuated:
                mujoco.mju_sparse2dense(
                    moment,
                    data.actuator_moment,
                    data.moment_rownnz,
                    data.moment_rowadr,
                    data.moment_colind,
                )
                rhs = self._gain[:, None] * moment
            else:
                rhs = np.eye(nv)
            mujoco.mj_solveM(self.model, data, solved, np.ascontiguousarray(rhs))
            return np.concatenate([np.zeros((n - nv, cols)), solved.T])

        with self._lock:
            return rows(one, (n,), (n, cols), x)

    def host_input_map(self, x: ArrayLike) -> np.ndarray:
        """``g(x)`` (..., n, m) by MuJoCo on the host (the numbers a controller is given)."""
        return self._host_maps(x, "input")

    def host_disturbance_map(self, x: ArrayLike) -> np.ndarray:
        """``k(x)`` (..., n, s) by MuJoCo on the host."""
        return self._host_maps(x, "disturbance")

    def dynamics(self, x: ArrayLike, u: ArrayLike, a: ArrayLike, d: ArrayLike) -> jax.Array:
        """``ẋ`` at one state by one ``mj_forward`` (controls ``u + a``; ``d`` as configured)."""
        x_ = jnp.asarray(x, dtype=jnp.float64)
        v = jnp.asarray(u, dtype=jnp.float64) + jnp.asarray(a, dtype=jnp.float64)
        d_ = jnp.asarray(d, dtype=jnp.float64)
        return host_call(self.host_dynamics, (self.n_state,), x_, v, d_)

    def drift(self, x: jax.Array) -> jax.Array:
        """``f(x)``: MuJoCo's ``(q̇, qacc)`` at zero controls and forces."""
        x_ = jnp.asarray(x, dtype=jnp.float64)
        zeros = (jnp.zeros(self.n_input), jnp.zeros(self.n_disturbance))
        return host_call(self.host_dynamics, (self.n_state,), x_, *zeros)

    def input_map(self, x: jax.Array) -> jax.Array:
        """``g(x) = [0; M(q)⁻¹ Bᵀ]`` from MuJoCo."""
        x_ = jnp.asarray(x, dtype=jnp.float64)
        return host_call(self.host_input_map, (self.n_state, self.n_input), x_)

    def disturbance_map(self, x: jax.Array) -> jax.Array:
        """``k(x)``: ``g(x)`` or ``[0; M(q)⁻¹]`` (``disturbance``)."""
        x_ = jnp.asarray(x, dtype=jnp.float64)
        shape = (self.n_state, self.n_disturbance)
        return host_call(self.host_disturbance_map, shape, x_)

    def linearization(self, x0: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B) = (∂f/∂x(x0), g(x0))``, ``A`` by central differences of MuJoCo's rates
        (step ``1e-6 · max(1, |x_j|)``; MuJoCo is not differentiable by JAX)."""
        n = self.n_state
        x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=np.float64)
        v, d = np.zeros(self.n_input), np.zeros(self.n_disturbance)
        A = np.empty((n, n))
        for j in range(n):
            h = 1e-6 * max(1.0, abs(float(x[j])))
            e = np.zeros(n)
            e[j] = h
            hi = self.host_dynamics(x + e, v, d)
            lo = self.host_dynamics(x - e, v, d)
            A[:, j] = (hi - lo) / (2.0 * h)
        return A, self.host_input_map(x)
