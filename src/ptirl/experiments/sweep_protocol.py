"""The sweep's data protocol: the stages of ``ptirl run`` folded once per method, ``ū`` and
(per-deadline protocol) deadline, and the gains at each deadline from the factory.

:func:`data_protocol` runs :func:`ptirl.experiments.stages.stages_for` of the scenario (the
bank as :class:`~ptirl.experiments.stages.SharedBank` in the shared protocol), so every
option of the scenario's ``[learner]`` works in a sweep as in ``ptirl run``. A searched
policy acting for the whole run is carried (:func:`frozen_policy`); a stage that leaves
another policy acting in the online run (:func:`sweep_problem`: the Koopman policy, a search
handing over at a time) is not, and :class:`~ptirl.experiments.sweep.SweepSpec` refuses it at
validation. In the shared protocol a carried policy is the one found at the scenario's own
deadline, applied at every deadline of the grid; ``"per-deadline"`` searches at each.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ptirl.design import DesignResult
from ptirl.experiments import stages
from ptirl.experiments.batch import DataInputs
from ptirl.experiments.build import (
    ScenarioError,
    build_scenario,
    critic_gain,
    design_for,
    game_lambda_x,
)
from ptirl.experiments.run import describe
from ptirl.experiments.scenario import (
    FiniteDifferenceSpec,
    ModelBasedSpec,
    Scenario,
    updated,
)

__all__ = [
    "DataBank",
    "data_protocol",
    "frozen_policy",
    "gains",
    "protocol_scenario",
    "sweep_problem",
]


@dataclass(frozen=True)
class DataBank:
    """The outcome of the data protocol for one method and ``ū`` (and deadline)."""

    weights0: np.ndarray
    omega: np.ndarray
    target0: np.ndarray
    target1: np.ndarray
    filled: np.ndarray
    sigma_min: float
    cond: float
    deadline: float  # the T_p at which the protocol was run
    data_time: float

    def inputs(self) -> DataInputs:
        """The bank as the batch program's shared inputs."""
        return DataInputs(self.weights0, self.omega, self.target0, self.target1, self.filled)


#: Data banks already measured in this process, by (scenario, deadline, shared): the
#: protocol is deterministic, so a second sweep of the same scenario reuses them.
_BANKS: dict[tuple[str, float, bool], DataBank] = {}


def data_protocol(
    sc: Scenario, deadline: float, *, shared: bool, note: Callable[[str], None]
) -> DataBank:
    """The data protocol of ``ptirl run`` at ``deadline``: the same stages
    (:func:`ptirl.experiments.stages.stages_for`) folded on the scenario at that deadline,
    so the bank equals the one ``ptirl run`` builds for it. ``shared``: the final bank is
    :class:`~ptirl.experiments.stages.SharedBank` (measured with ``λx = 0`` and ``λx = 1`` on
    the same windows, ``target1 = c₁ − c₀``), so that it serves every deadline. Raises
    :class:`~ptirl.experiments.build.ScenarioError` for a scenario the sweep cannot run
    (:func:`sweep_problem`) or a protocol that stopped. Results are kept for the process
    (:data:`_BANKS`).
    """
    key = (sc.model_dump_json(), float(deadline), bool(shared))
    if key not in _BANKS:
        if len(_BANKS) >= 32:
            _BANKS.pop(next(iter(_BANKS)))
        _BANKS[key] = _measure_bank(sc, deadline, shared=shared, note=note)
    else:
        note("data bank measured before in this process: reused")
    return _BANKS[key]


def protocol_scenario(sc: Scenario, deadline: float) -> Scenario:
    """``sc`` with its deadline at ``deadline`` (the per-deadline protocol): the scenario whose
    ``ptirl run`` the sweep's protocol at that deadline repeats."""
    if float(deadline) == float(sc.design.deadline):
        return sc
    horizon = max(sc.simulation.horizon, float(deadline))  # the protocol does not read it
    return updated(sc, {"design": {"deadline": deadline}, "simulation": {"horizon": horizon}})


def frozen_policy(sc: Scenario) -> bool:
    """True when the protocol of ``sc`` leaves its searched critic weights acting for the
    whole run (``learner.search`` with ``until`` unset): the batched loop carries that
    policy (:class:`~ptirl.experiments.batch.SimulatorConfig` ``frozen_policy``)."""
    spec = sc.learner.search
    if not isinstance(spec, FiniteDifferenceSpec | ModelBasedSpec):
        return False
    return sc.learner.data == "bank" and spec.until is None


def sweep_problem(sc: Scenario) -> str | None:
    """Why ``ptirl sweep`` cannot run ``sc`` (one line), or ``None``: a stage of its
    protocol that leaves a policy acting in the online run that the batched loop does not
    carry (:meth:`ptirl.experiments.stages.Stage.online_policy`): the Koopman policy, or a
    searched policy that hands over at a time ``until``. A searched policy acting for the
    whole run is carried (:func:`frozen_policy`)."""
    if frozen_policy(sc):
        return None
    for stage in stages.stages_for(sc):
        key = stage.online_policy()
        if key is not None:
            return (
                f"ptirl sweep cannot run {key}: the batched loop carries a searched policy "
                "acting for the whole run (until unset) or none; set it to 0 (the critic's "
                "policy from t = 0) or unset it, or use ptirl run"
            )
    return None


def _measure_bank(
    sc: Scenario, deadline: float, *, shared: bool, note: Callable[[str], None]
) -> DataBank:
    problem = sweep_problem(sc)
    if problem is not None:
        raise ScenarioError(problem)
    at = protocol_scenario(sc, deadline)
    ctx = stages.start(at, build_scenario(at), progress=note)
    try:
        ctx = stages.fold(stages.stages_for(at, shared_bank=shared), ctx)
    except stages.PipelineStopped as stop:
        raise ScenarioError(f"{stop.phase} stopped: {describe(stop.cause)}") from None
    k = at.design.stack_size
    smin, cond = ctx.stack_sigma
    return DataBank(
        np.asarray(ctx.weights),
        np.asarray(ctx.stack.omega),
        np.asarray(ctx.stack.target),
        ctx.target1 if ctx.target1 is not None else np.zeros(k),
        np.asarray(ctx.stack.filled),
        smin,
        cond,
        deadline,
        ctx.data_time,
    )


def gains(sc: Scenario, deadline: float, bank: DataBank) -> tuple[float, float, DesignResult]:
    """``(λx, critic gain, design)`` at ``deadline`` for the scenario's method."""
    n_basis = bank.weights0.shape[0]
    res = design_for(sc.design, deadline=deadline, n_basis=n_basis)
    if sc.learner.sigma_min_source == "stack" and sc.learner.data == "bank":
        res = design_for(sc.design, deadline=deadline, n_basis=n_basis, sigma_min=bank.sigma_min)
    return game_lambda_x(sc, res), critic_gain(sc, res), res
