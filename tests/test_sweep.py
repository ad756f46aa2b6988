"""``ptirl sweep``: batched runs equal single runs, sampling, statistics, minimum deadline, Dask."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ptirl  # noqa: F401  (float64 on import)

# isort: split
import jax
import jax.numpy as jnp

from ptirl.cli import main
from ptirl.experiments import runner as R
from ptirl.experiments.batch import (
    BatchSimulator,
    ChunkTask,
    DataInputs,
    LocalExecutor,
    RunInputs,
    SignalParams,
    SimulatorConfig,
    batched_prox_step,
    certified_bound,
    multisine,
    params_of,
)
from ptirl.experiments.protocol import build_stack
from ptirl.experiments.scenario import Scenario, updated
from ptirl.experiments.sweep import (
    InitialStateSpec,
    MinDeadlineSpec,
    SignalFamilySpec,
    SweepSpec,
    data_protocol,
    draw_runs,
    load_sweep,
    run_sweep,
    sample_initial_states,
    sample_signal_params,
)
from ptirl.learner import PredefinedTimeCritic, ReplayStack, prox_step
from ptirl.signals import DecayingMultiSine, PaperAttack, PaperDisturbance
from ptirl.simulate import simulate
from test_cli_run import SMALL as RUN_SMALL

# The small Vamvoudakis–Lewis scenario of tests/test_cli_run.py, with λx from the design
# (so the traced λx matters) and a terminal radius the short runs can reach.
SMALL = RUN_SMALL.replace("lambda_x = 0.0", 'lambda_x = "design"').replace(
    "omega_radius = 10.0\n", "omega_radius = 10.0\nr_x = 0.3\n"
)
assert 'lambda_x = "design"' in SMALL  # the replacements found their lines
assert "r_x = 0.3" in SMALL

RTOL = 1e-9
# The critic's damped-Newton solve stops when a step is below 1e-12 (1 + ‖W‖∞); the batched
# and the one-by-one runs differ by the rounding of their products, which a run carries
# along. The states agree to RTOL; the weights and inputs to this.
RTOL_CRITIC = 1e-7


@pytest.fixture(scope="module")
def small() -> Scenario:
    return Scenario.model_validate(tomllib.loads(SMALL))


# --------------------------------------------------------------------------- signals, sampling


def test_multisine_is_the_decaying_multisine() -> None:
    for sig in (PaperAttack(), PaperDisturbance()):
        p = params_of(sig)
        for t in (0.0, 0.37, 5.1):
            np.testing.assert_array_equal(np.asarray(multisine(p, t)), np.asarray(sig(t)))


def test_random_signals_respect_the_bound_on_a_dense_grid() -> None:
    fam = SignalFamilySpec(kind="random", bound=1.7, amplitude_range=(0.5, 1.0))
    p = sample_signal_params(fam, PaperAttack(), 64, np.random.default_rng(3))
    t = np.linspace(0.0, 30.0, 30001)
    # s_i(t) for every run on the grid: (runs, t, dim)
    arg = p.freqs[:, None] * t[None, :, None, None] + p.phases[:, None]
    s = np.exp(-p.decay[:, None, None] * t[None, :, None]) * np.sum(
        p.amplitudes[:, None] * np.sin(arg), axis=-1
    )
    peak = np.max(np.linalg.norm(s, axis=-1), axis=1)
    assert np.all(peak <= 1.7 * (1 + 1e-12))
    bounds = certified_bound(p.amplitudes)
    assert np.all(bounds <= 1.7 * (1 + 1e-12))
    assert np.all(bounds >= 0.5 * 1.7 * (1 - 1e-12))
    assert np.all((p.decay >= 0.1) & (p.decay <= 0.5))
    for i in range(3):
        sig = DecayingMultiSine(p.amplitudes[i], p.freqs[i], p.phases[i], p.decay[i])
        assert sig.bound <= 1.7 * (1 + 1e-12)
    assert peak.max() > 0.5  # not trivially small: the draws use the room they are given


def test_sampling_is_reproducible_and_in_omega() -> None:
    shells = InitialStateSpec(radii=[0.5, 1.0, 2.0])
    x0, r = sample_initial_states(shells, 10, 4, 4.0, np.random.default_rng(0))
    np.testing.assert_allclose(np.linalg.norm(x0, axis=1), r, rtol=1e-14)
    assert list(r) == [0.5] * 4 + [1.0] * 3 + [2.0] * 3
    again, _ = sample_initial_states(shells, 10, 4, 4.0, np.random.default_rng(0))
    np.testing.assert_array_equal(x0, again)
    other, _ = sample_initial_states(shells, 10, 4, 4.0, np.random.default_rng(1))
    assert not np.allclose(x0, other)
    box = InitialStateSpec(sampling="box", low=[-3.0, -3.0], high=[3.0, 1.0])
    xb, rb = sample_initial_states(box, 200, 2, 2.5, np.random.default_rng(0))
    assert np.all(np.linalg.norm(xb, axis=1) <= 2.5)
    assert np.all((xb >= [-3, -3]) & (xb <= [3, 1]))
    np.testing.assert_allclose(rb, np.linalg.norm(xb, axis=1))
    pts = InitialStateSpec(sampling="list", points=[[0.1, 0.2], [0.3, 0.4]])
    xl, _ = sample_initial_states(pts, 3, 2, 4.0, np.random.default_rng(0))
    np.testing.assert_array_equal(xl, [[0.1, 0.2], [0.3, 0.4], [0.1, 0.2]])
    with pytest.raises(ValueError, match="exceed"):
        sample_initial_states(InitialStateSpec(radii=[5.0]), 2, 2, 4.0, np.random.default_rng(0))


# --------------------------------------------------------------------------- the batched critic


def _prox_problems(b: int, k: int, n: int, rng: np.random.Generator) -> tuple[Any, ...]:
    stack = rng.standard_normal((k, n)) * 0.1
    online = rng.standard_normal((b, n)) * 0.1
    target = rng.standard_normal((b, k + 1)) * 0.05
    mask = np.ones((b, k + 1), dtype=bool)
    mask[:, -1] = rng.uniform(size=b) > 0.3
    weights = rng.standard_normal((b, n))
    step = 10.0 ** rng.uniform(-1, 3, size=b)
    return weights, stack, online, target, mask, step


@pytest.mark.slow
def test_batched_prox_step_equals_prox_step_lane_by_lane() -> None:
    exponents = (0.5, 2.0)
    w, stack, online, target, mask, step = _prox_problems(19, 30, 6, np.random.default_rng(0))
    omega = np.concatenate([np.broadcast_to(stack, (19, 30, 6)), online[:, None]], axis=1)
    shared = jax.jit(
        lambda *a: batched_prox_step(a[0], a[2], a[3], a[4], a[5], exponents, stack=a[1])
    )(w, stack, online, target, mask, step)
    general = jax.jit(lambda *a: batched_prox_step(*a, exponents))(w, omega, target, mask, step)
    # plain vmap of prox_step: every lane iterates as prox_step does on its own
    refs = jax.jit(jax.vmap(lambda *a: prox_step(*a, exponents)))(w, omega, target, mask, step)
    for i, ref in enumerate(np.asarray(refs)):
        # both stop when a Newton step is below 1e-12 (1 + ‖W‖∞), from iterates that differ
        # by the rounding of the batched products
        atol = RTOL_CRITIC / 10 * (1.0 + float(np.max(np.abs(ref))))
        np.testing.assert_allclose(shared[i], ref, rtol=RTOL, atol=atol)
        np.testing.assert_allclose(general[i], ref, rtol=RTOL, atol=atol)


# --------------------------------------------------------------------------- batch = one by one


def _data(sc: Scenario, sim: BatchSimulator, w0: np.ndarray) -> tuple[DataInputs, ReplayStack]:
    res = R.design_for(sc.design, n_basis=sim.basis.size)
    ctrl = replace(sim.template, game=replace(sim.template.game, lambda_x=jnp.asarray(1.0)))
    ctrl = replace(ctrl, critic=R.build_critic(sc, res), off_policy="full")
    stack = build_stack(
        sim.plant,
        ctrl,
        jnp.asarray(w0),
        k=sc.design.stack_size,
        n_windows=sc.learner.bank.windows,
        radius=1.0,
        rng=np.random.default_rng(0),
    )
    target1 = np.linspace(0.0, 1e-3, stack.target.shape[0])  # exercise the retargeting
    data = DataInputs(
        w0, np.asarray(stack.omega), np.asarray(stack.target), target1, np.asarray(stack.filled)
    )
    return data, stack


def _reference(
    sc: Scenario,
    sim: BatchSimulator,
    data: DataInputs,
    inputs: RunInputs,
    i: int,
    t_final: float,
) -> tuple[Any, str, str | None]:
    """Run ``i`` of a batch through ``simulate`` with ordinary objects."""
    lam, gain = float(inputs.lambda_x[i]), float(inputs.gain[i])
    tmpl = sim.template
    game = replace(
        tmpl.game, lambda_x=jnp.asarray(lam), u_bar=jnp.asarray(inputs.u_bar[i], dtype=float)
    )
    p = sc.design
    ctrl = replace(
        tmpl, game=game, critic=PredefinedTimeCritic(gain=gain, gamma1=p.gamma1, gamma2=p.gamma2)
    )

    def sig(params: SignalParams) -> DecayingMultiSine:
        return DecayingMultiSine(
            params.amplitudes[i], params.freqs[i], params.phases[i], float(params.decay[i])
        )

    stack = ReplayStack(
        jnp.asarray(data.omega),
        jnp.asarray(data.target0 + lam * data.target1),
        jnp.asarray(data.filled),
    )
    _, traj = simulate(
        sim.plant,
        ctrl,
        inputs.x0[i],
        ctrl.init(jnp.asarray(data.weights0), stack),
        attack=sig(inputs.attack),
        disturbance=sig(inputs.disturbance),
        t_final=t_final,
    )
    status, reason, cut = R.check_trajectory(traj, sc.simulation.omega_radius)
    return cut, status, reason


def _compare(out: dict[str, np.ndarray], i: int, cut: Any, status: str, sc: Scenario) -> None:
    n_good = len(cut.t)
    u_scale = float(np.max(np.abs(cut.u))) + 1e-300
    w_scale = float(np.max(np.abs(cut.weights)))
    np.testing.assert_allclose(out["traj_x"][i][:n_good], cut.x, rtol=RTOL, atol=1e-12)
    np.testing.assert_allclose(
        out["traj_u"][i][:n_good], cut.u, rtol=RTOL_CRITIC, atol=RTOL_CRITIC * u_scale
    )
    np.testing.assert_allclose(
        out["traj_weights"][i][:n_good],
        cut.weights,
        rtol=RTOL_CRITIC,
        atol=RTOL_CRITIC * w_scale,
    )
    norm = np.linalg.norm(cut.x, axis=1)
    assert int(out["n_good"][i]) == n_good
    np.testing.assert_allclose(out["final_norm"][i], norm[-1], rtol=RTOL)
    np.testing.assert_allclose(out["max_abs_u"][i], np.max(np.abs(cut.u), axis=0), rtol=RTOL_CRITIC)
    entry = R.entry_time(cut.t, norm, sc.simulation.r_x)
    last = int(out["last_outside"][i])
    mine = 0.0 if last < 0 else (None if last == n_good - 1 else (last + 1) * (cut.t[1]))
    assert (entry is None) == (mine is None)
    if entry is not None and mine is not None:
        assert math.isclose(entry, mine, rel_tol=1e-12)


@pytest.mark.slow
def test_batched_manipulator_runs_equal_simulate() -> None:
    """The paper's plant and signal family, three runs at two deadlines in one call."""
    sc = Scenario.model_validate(
        {"design": {"stack_size": 20}, "learner": {"bank": {"windows": 40}}}
    )
    n_steps = 150
    sim = BatchSimulator(SimulatorConfig(scenario=sc, n_steps=n_steps, keep_trajectories=True))
    w0 = np.array([3.0, 0.5, 0.2, 0.1, 2.0, 0.1, 0.2, 0.4, 0.05, 0.3])
    data, _ = _data(sc, sim, w0)
    rng = np.random.default_rng(1)
    fam = SignalFamilySpec(kind="random")
    att = sample_signal_params(fam, PaperAttack(), 3, rng)
    dist = sample_signal_params(fam, PaperDisturbance(), 3, rng)
    r1 = R.design_for(sc.design, deadline=2.2, n_basis=10)
    r2 = R.design_for(sc.design, deadline=10.0, n_basis=10)
    inputs = RunInputs(
        x0=np.array([[1.47, -1.155, 0.42, -0.315], [0.3, 0.2, -0.1, 0.4], [-0.5, 0.6, 0.2, 0.0]]),
        attack=att,
        disturbance=dist,
        lambda_x=np.array([r1.lambda_x, r1.lambda_x, r2.lambda_x]),
        gain=np.array([r1.alpha_c, r1.alpha_c, r2.alpha_c]),
        u_bar=np.full((3, 2), 8.0),
        deadline_index=np.array([100, 100, 120]),
    )
    out = sim.run(inputs, data)
    for i in (0, 2):
        cut, status, _ = _reference(sc, sim, data, inputs, i, n_steps * sc.simulation.dt)
        assert status == "ok"
        _compare(out, i, cut, status, sc)
    # a second call with other values does not recompile
    out2 = sim.run(jax.tree.map(lambda a: np.asarray(a)[::-1].copy(), inputs), data)
    assert sim.n_traces == 1
    np.testing.assert_allclose(out2["final_norm"][0], out["final_norm"][2], rtol=RTOL)


@pytest.mark.slow
def test_a_run_that_leaves_omega_is_cut_like_ptirl_run(small: Scenario) -> None:
    """Failure handling: the batch freezes a run at its exit from Ω and reports what the
    trajectory cut there gives; the other runs of the batch are unaffected."""
    sc = small.model_copy(
        update={"simulation": small.simulation.model_copy(update={"omega_radius": 0.75})}
    )
    n_steps = 400
    sim = BatchSimulator(SimulatorConfig(scenario=sc, n_steps=n_steps, keep_trajectories=True))
    data, _ = _data(sc, sim, np.array([0.3, 0.0, 1.5]))
    # a slow push of 30 (a ≈ 30 cos(0.1 t)) drives runs 0 and 2 out of Ω; run 1 has none
    one = np.ones((3, 1, 1))
    att = SignalParams(one * [[[30.0]], [[0.0]], [[30.0]]], 0.1 * one, 1.5 * one, np.zeros(3))
    zero = SignalParams(0 * one, one, 0 * one, np.zeros(3))
    res = R.design_for(sc.design, n_basis=3)
    inputs = RunInputs(
        x0=np.array([[0.5, -0.5], [0.1, 0.1], [0.6, 0.3]]),
        attack=att,
        disturbance=zero,
        lambda_x=np.full(3, res.lambda_x),
        gain=np.full(3, res.alpha_c),
        u_bar=np.full((3, 1), 1000.0),
        deadline_index=np.full(3, 200),
    )
    out = sim.run(inputs, data)
    statuses = []
    for i in range(3):
        cut, status, reason = _reference(sc, sim, data, inputs, i, n_steps * sc.simulation.dt)
        statuses.append(status)
        _compare(out, i, cut, status, sc)
        assert (out["fail_index"][i] >= 0) == (status == "failed")
        if status == "failed":
            assert "left Ω" in str(reason)
    assert set(statuses) == {"failed", "ok"}


# --------------------------------------------------------------------------- the sweep


def _spec(small: Scenario, **kw: Any) -> SweepSpec:
    """The tests' sweep: every variant compiles to the same program (batches of 8)."""
    base: dict[str, Any] = {
        "scenario": small,
        "n_runs": 12,
        "deadlines": [0.5, 1.0],
        "initial_states": InitialStateSpec(radii=[0.3, 0.6]),
        "attack": SignalFamilySpec(kind="random", bound=0.5),
        "disturbance": SignalFamilySpec(kind="zero"),
        "chunk_size": 8,
    }
    return SweepSpec(**{**base, **kw})


@pytest.fixture(scope="module")
def grid(small: Scenario) -> Any:
    return run_sweep(_spec(small))


@pytest.mark.slow
def test_sweep_statistics(grid: Any) -> None:
    runs = grid.runs
    assert len(runs["run"]) == 24
    assert not grid.interrupted
    assert grid.n_done == grid.n_planned == 24
    # the same draws at every deadline (common random numbers)
    a, b = (runs["deadline"] == t for t in (0.5, 1.0))
    np.testing.assert_array_equal(runs["x0_1"][a], runs["x0_1"][b])
    assert np.all(runs["attack_bound"] <= 0.5 * (1 + 1e-12))
    rows = {(r["deadline"], r["radius"]): r for r in grid.statistics}
    assert set(rows) == {(t, r) for t in (0.5, 1.0) for r in (0.3, 0.6, None)}
    for r in grid.statistics:
        sel = runs["deadline"] == r["deadline"]
        if r["radius"] is not None:
            sel &= runs["radius"] == r["radius"]
        assert r["n_runs"] == sel.sum() == r["n_ok"] + r["n_failed"]
        assert r["fraction_meets_deadline"] == pytest.approx(np.mean(runs["meets_deadline"][sel]))
        assert r["fraction_meets_deadline"] <= r["fraction_inside_at_deadline"] + 1e-12
    # meeting the deadline: entered r_x by T_p and stayed inside
    meets = runs["meets_deadline"]
    assert np.all(runs["entry_time"][meets] <= runs["deadline"][meets])
    assert np.all(runs["u_bound_respected"])
    # a longer deadline has smaller gains: here it still meets its (longer) deadline more often
    assert (
        rows[(1.0, None)]["fraction_meets_deadline"] >= rows[(0.5, None)]["fraction_meets_deadline"]
    )
    designs = {d["deadline"]: d for d in grid.designs}
    assert designs[0.5]["gain"] > designs[1.0]["gain"]
    assert designs[0.5]["lambda_x"] > designs[1.0]["lambda_x"]


@pytest.mark.slow
def test_shared_bank_is_the_bank_retargeted(small: Scenario) -> None:
    """The shared protocol's stack at λx equals the bank measured at λx (what depends on
    T_p is only the targets, linearly in λx)."""
    res = R.design_for(small.design, n_basis=3)
    shared = data_protocol(small, 1.0, shared=True, note=lambda s: None)
    direct = data_protocol(small, 1.0, shared=False, note=lambda s: None)
    np.testing.assert_array_equal(shared.omega, direct.omega)
    np.testing.assert_allclose(
        shared.target0 + res.lambda_x * shared.target1, direct.target0, rtol=1e-10, atol=1e-15
    )
    assert np.all(direct.target1 == 0)


@pytest.mark.slow
def test_per_deadline_sweep_equals_ptirl_run(small: Scenario) -> None:
    """Per-deadline protocol: a sweep's nominal run is ``ptirl run`` of that scenario."""
    sc0 = small
    spec = SweepSpec(
        scenario=sc0,
        n_runs=1,
        protocol="per-deadline",
        initial_states=InitialStateSpec(sampling="list", points=[list(sc0.simulation.x0)]),
    )
    sweep = run_sweep(spec).run_rows()[0]
    ref = R.run_scenario(sc0).metrics
    for key in ("state_norm_at_deadline", "max_abs_u", "final_state_norm"):
        assert sweep[key] == pytest.approx(ref[key], rel=RTOL)
    assert (sweep["entry_time"] is None) == (ref["entry_time"] is None)


@pytest.mark.slow
def test_min_deadline_search(small: Scenario) -> None:
    spec = _spec(
        small,
        grid=False,
        min_deadline=MinDeadlineSpec(
            runs_per_radius=4, u_bar_scales=[1.0], max_steps=3, fraction=0.75, high=1.0
        ),
    )
    res = run_sweep(spec)
    assert len(res.min_deadline) == 2
    for row in res.min_deadline:
        assert row["verdict"] in ("bracketed", "met at low", "infeasible up to high")
        evals = {e["deadline"]: e["fraction_meets"] for e in row["evaluations"]}
        if row["deadline_min"] is not None:
            lo, hi = row["bracket"]
            assert lo <= row["deadline_min"] <= hi <= 1.0
            assert evals[row["deadline_min"]] >= 0.75
    # the search's runs are kept, one row per run and step
    assert len(res.search_runs["run"]) == sum(4 * len(r["evaluations"]) for r in res.min_deadline)


class _StopAfter(LocalExecutor):
    """Ctrl-C after the first chunk."""

    def map(self, tasks: Any) -> Any:
        it = super().map(tasks)
        yield next(it)
        raise KeyboardInterrupt


def test_ctrl_c_keeps_the_chunks_done(small: Scenario) -> None:
    res = run_sweep(_spec(small), executor=_StopAfter())
    assert res.interrupted
    assert (res.n_done, res.n_planned) == (8, 24)
    assert sum(r["n_runs"] for r in res.statistics if r["radius"] is None) == 8


# --------------------------------------------------------------------------- CLI


@pytest.mark.slow
def test_cli_sweep_writes_tables_and_figures(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(
        SMALL
        + "\n[sweep]\nn_runs = 6\nchunk_size = 8\n[sweep.attack]\nbound = 0.5\n"
        + "[sweep.disturbance]\nkind = 'zero'\n",
        encoding="utf-8",
    )
    out = tmp_path / "out"
    code = main(
        ["sweep", str(path), "--out", str(out), "--radii", "0.3", "0.6",
         "--deadlines", "0.5", "1.0", "--seed", "4"]
    )  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["runs_done"], summary["interrupted"]) == (12, False)
    assert (summary["spec"]["seed"], summary["spec"]["n_runs"]) == (4, 6)
    assert (out / "runs.csv").read_text().count("\n") == 13
    for name in ("statistics.csv", "norms.npz", "compliance.png", "entry_time_hist.png"):
        assert (out / name).exists(), name
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete"


def test_cli_sweep_rejects_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "s.toml"
    path.write_text(SMALL + "\n[sweep]\nn_runs = 0\n", encoding="utf-8")
    assert main(["sweep", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ptirl sweep: error:")
    assert "n_runs" in err
    assert "\n" not in err
    assert main(["sweep", "paper-tp2.2", "--deadlines", "20", "--out", str(tmp_path / "o")]) == 2
    assert "horizon" in capsys.readouterr().err


def test_method_flags_with_one_law_twice_get_distinct_labels() -> None:
    from ptirl.experiments.sweep_methods import method_tables

    tables = method_tables(["predefined_time", "gradient:100", "gradient:1000"])
    spec = load_sweep("paper-tp2.2", {"methods": tables})
    assert [m.label for m in spec.method_list] == [
        "predefined_time",
        "gradient:100",
        "gradient:1000",
    ]
    assert [m.gain for m in spec.method_list] == [None, 100.0, 1000.0]


@pytest.mark.slow
def test_cli_method_flags_compare_laws(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "s.toml"
    path.write_text(SMALL + "\n[sweep.disturbance]\nkind = 'zero'\n", encoding="utf-8")
    out = tmp_path / "out"
    code = main(
        ["sweep", str(path), "--out", str(out), "--radii", "0.3", "--n-runs", "2",
         "--deadlines", "1.0", "--method", "predefined_time", "--method", "gradient:1000",
         "--no-figures"]
    )  # fmt: skip
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    methods = summary["spec"]["methods"]
    assert [(m["law"], m["gain"]) for m in methods] == [
        ("predefined_time", None),
        ("gradient", 1000.0),
    ]
    with (out / "statistics.csv").open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert {r["method"] for r in rows} == {"predefined_time", "gradient"}
    capsys.readouterr()
    # a law that needs a gain, a bad gain, an unknown law: one line, exit 2
    for bad, word in (("fixed_time", "gain"), ("gradient:fast", "number"), ("newton", "law")):
        assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--method", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert word in err, (bad, err)
        assert "\n" not in err


# --------------------------------------------------------------------------- Dask


@pytest.mark.slow
@pytest.mark.skipif(
    importlib.util.find_spec("distributed") is None,
    reason="dask.distributed is not installed (optional extra: pip install 'ptirl[distributed]')",
)
def test_dask_local_cluster_gives_the_local_results(small: Scenario) -> None:
    import distributed

    from ptirl.experiments.batch import DaskExecutor

    spec = _spec(small, n_runs=8)
    local = run_sweep(spec)
    with (
        distributed.LocalCluster(
            n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = run_sweep(spec, executor=DaskExecutor(client))
        assert len(client.scheduler_info()["workers"]) == 2
    for key, col in local.runs.items():
        if col.dtype.kind == "f":
            np.testing.assert_array_equal(remote.runs[key], col, err_msg=key)
        else:
            assert list(remote.runs[key]) == list(col), key


def test_chunk_task_is_plain_data(small: Scenario) -> None:
    """What a Dask worker receives pickles (no closures, no JAX objects)."""
    import pickle

    cfg = SimulatorConfig(scenario=small, n_steps=10).model_dump_json()
    z = np.zeros((1, 1, 3))
    sig = SignalParams(z, z, z, np.zeros(1))
    task = ChunkTask(
        cfg,
        RunInputs(
            np.zeros((1, 2)), sig, sig, np.zeros(1), np.ones(1), np.ones((1, 1)), np.zeros(1, int)
        ),
        DataInputs(np.zeros(3), np.zeros((20, 3)), np.zeros(20), np.zeros(20), np.zeros(20, bool)),
        1,
    )
    assert pickle.loads(pickle.dumps(task)).config_json == cfg


# --------------------------------------------------------------------------- figures


def test_feasibility_figure_keeps_infeasible_marks_of_each_u_bar_apart() -> None:
    import matplotlib.pyplot as plt

    from ptirl.plotting import plot_entry_histograms, plot_feasibility

    r = np.array([0.55, 1.02, 1.48])
    curves = {
        f"ū = {b:g}": (r, np.array([2.0, 3.0, np.nan]), np.array([1.8, 2.7, 5.0]),
                       np.array([2.0, 3.0, 6.0]))
        for b in (8.0, 6.0)
    }  # fmt: skip
    fig = plot_feasibility(curves, fraction=0.95)
    ax = fig.axes[0]
    marks = [ln for ln in ax.get_lines() if ln.get_marker() == "x"]
    assert len(marks) == 2
    xs = [float(m.get_xdata()[0]) for m in marks]
    assert xs[0] != xs[1]  # nudged apart, not drawn on top of each other
    assert all(abs(x - 1.48) < 0.05 for x in xs)
    assert all(float(m.get_ydata()[0]) == 6.0 for m in marks)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "ū = 8: none met up to 6 s" in labels
    # each mark has the colour of its curve
    # (each ū has its own marker: the curves are the lines with a marker other than the "x")
    colours = [ln.get_color() for ln in ax.get_lines() if ln.get_marker() in ("o", "s")]
    assert len(colours) == 2
    assert [m.get_color() for m in marks] == colours
    plt.close(fig)
    # run counts are whole numbers on the histogram axis
    fig = plot_entry_histograms({"T_p = 2.2": np.array([0.5, 0.9, 1.2, np.nan])})
    ticks = fig.axes[0].get_yticks()
    assert np.all(ticks == np.round(ticks))
    plt.close(fig)


@pytest.mark.parametrize(
    ("learner", "key"),
    [
        (
            {"search": {"kind": "finite-difference", "iterations": 2, "until": 1.0}},
            "learner.search.until",
        ),
        (
            {"warm_start": {"kind": "koopman", "proceed_without_certificate": True}},
            "learner.warm_start.policy_until",
        ),
    ],
)
def test_sweep_refuses_a_policy_acting_online_at_validation(
    small: Scenario, learner: dict, key: str
) -> None:
    sc = updated(small, {"learner": learner})
    with pytest.raises(ValueError, match="invalid sweep") as info:
        load_sweep_from(sc)
    msg = str(info.value)
    assert key in msg
    assert "\n" not in msg
    with pytest.raises(R.ScenarioError, match=key):
        data_protocol(sc, sc.design.deadline, shared=False, note=lambda msg: None)


def load_sweep_from(sc: Scenario) -> SweepSpec:
    """``load_sweep`` of a scenario object (its validation, without a file)."""
    from pydantic import ValidationError

    from ptirl.experiments.scenario import format_validation_error

    try:
        return SweepSpec.model_validate({"scenario": sc})
    except ValidationError as exc:
        raise ValueError(f"invalid sweep: {format_validation_error(exc)}") from None


def _searched(sc: Scenario, **search: Any) -> Scenario:
    """``sc`` with a two-iteration finite-difference search of 0.5 s experiments."""
    tiny = {"kind": "finite-difference", "iterations": 2, "starts": 2, "horizon": 0.5, "dt": 0.01}
    return updated(sc, {"learner": {"search": {**tiny, **search}}})


@pytest.mark.slow
def test_sweep_runs_the_policy_search_handed_to_the_critic_at_t0(small: Scenario) -> None:
    """The search with ``until = 0``: the sweep folds the same stages as ``ptirl run``, so
    its bank and weights are the preparation's, bit for bit."""
    sc = _searched(small, until=0.0)
    bank = data_protocol(sc, sc.design.deadline, shared=False, note=lambda msg: None)
    prep = R.prepare_scenario(sc)
    np.testing.assert_array_equal(bank.weights0, prep.weights)
    np.testing.assert_array_equal(bank.omega, np.asarray(prep.stack.omega))
    np.testing.assert_array_equal(bank.target0, np.asarray(prep.stack.target))
    assert bank.data_time == prep.data_time
    assert bank.weights0.tolist() != R.build_scenario(sc).weights.tolist()  # the search moved


@pytest.mark.slow
def test_sweep_carries_a_searched_policy_acting_the_whole_run(small: Scenario) -> None:
    """The search with ``until`` unset: the batched loop applies the searched weights for the
    whole run while the critic learns, so the per-deadline sweep's nominal run is
    ``ptirl run``'s."""
    sc = _searched(small)
    spec = SweepSpec(
        scenario=sc,
        n_runs=1,
        protocol="per-deadline",
        initial_states=InitialStateSpec(sampling="list", points=[list(sc.simulation.x0)]),
    )
    sweep = run_sweep(spec).run_rows()[0]
    ref = R.run_scenario(sc).metrics
    for key in ("state_norm_at_deadline", "max_abs_u", "final_state_norm"):
        assert sweep[key] == pytest.approx(ref[key], rel=RTOL)
    # and the searched policy is what acted: without it the run differs
    plain = R.run_scenario(updated(sc, {"learner": {"search": {"until": 0.0}}})).metrics
    assert plain["final_state_norm"] != pytest.approx(ref["final_state_norm"], rel=1e-6)


def test_balls_sampling_is_uniform_in_the_ball() -> None:
    spec = InitialStateSpec(sampling="balls", radii=[2.0])
    x0s, labels = sample_initial_states(spec, 4000, 4, 4.0, np.random.default_rng(0))
    r = np.linalg.norm(x0s, axis=1)
    assert np.all(r <= 2.0)
    assert np.all(labels == 2.0)
    # P(‖x‖ <= r) = (r/2)^4 in the 4-ball
    for q in (0.5, 1.0, 1.5):
        assert np.mean(r <= q) == pytest.approx((q / 2.0) ** 4, abs=0.03)


@pytest.mark.slow
def test_balls_flag_keeps_the_files_radii(tmp_path: Path) -> None:
    """``--balls`` changes only the sampling of a file's ``[sweep.initial_states]``, and
    ``--horizon`` sets the runs' length; the minimum-deadline search draws in balls too."""
    path = tmp_path / "s.toml"
    path.write_text(
        SMALL + "\n[sweep]\nn_runs = 2\n[sweep.initial_states]\nradii = [1.0]\n",
        encoding="utf-8",
    )
    out = tmp_path / "out"
    code = main(
        ["sweep", str(path), "--out", str(out), "--balls", "--horizon", "1.5", "--no-figures"]
    )
    assert code == 0
    spec = json.loads((out / "summary.json").read_text())["spec"]
    assert spec["initial_states"]["sampling"] == "balls"
    assert spec["initial_states"]["radii"] == [1.0]
    assert spec["horizon"] == 1.5
    runs = (out / "runs.csv").read_text().splitlines()
    assert len(runs) == 3
    loaded = load_sweep(str(path))
    draws = draw_runs(loaded.model_copy(update={"initial_states": InitialStateSpec(
        sampling="balls", radii=[1.0])}), 50, [2.0], 1)  # fmt: skip
    r = np.linalg.norm(draws.x0, axis=1)
    assert np.all(r <= 2.0)
    assert np.min(r) < 1.5  # in the ball, not on the sphere
