"""ptirl: predefined-time resilient integral reinforcement learning.

``import ptirl`` is the public API: it switches JAX to float64 and gives the names below.
Everything else is reached through the modules (``ptirl.learner.replay``, …); a name with a
leading underscore is private, wherever it is.

Scenarios, runs and sweeps (the pipeline of ``ptirl run`` and ``ptirl sweep``):

* :class:`~ptirl.experiments.scenario.Scenario`, :func:`~ptirl.experiments.scenario.load_scenario`
  (a built-in name or a TOML file), :func:`~ptirl.experiments.scenario.validate_scenario`
  (a ``dict``), :func:`~ptirl.experiments.scenario.scenario_to_toml`, ``BUILTIN`` (the
  paper's two scenarios, by name);
* :func:`~ptirl.experiments.runner.check_scenario` (against its plant, without running);
* :func:`prepare` = :func:`~ptirl.experiments.runner.prepare_scenario` (objects, gains and
  the data protocol) → :class:`~ptirl.experiments.runner.PreparedScenario`;
  :func:`~ptirl.experiments.runner.run_prepared` (the online run, from any ``x0`` or critic);
  :func:`run` = :func:`~ptirl.experiments.runner.run_scenario` (both in one) →
  :class:`~ptirl.experiments.runner.RunResult` (``.trajectory``, ``.metrics``,
  ``.summary()``); :class:`~ptirl.experiments.runner.ScenarioError` and
  :class:`~ptirl.experiments.runner.RunInterrupted` are what they raise;
* :class:`~ptirl.experiments.sweep.SweepSpec`, :func:`~ptirl.experiments.sweep.load_sweep`,
  :func:`~ptirl.experiments.sweep.run_sweep` → :class:`~ptirl.experiments.sweep.SweepResult`.

The pieces, to build a controller by hand:

* design: :class:`~ptirl.design.parameters.DesignParameters`,
  :func:`~ptirl.design.parameters.load_design_parameters`,
  :class:`~ptirl.design.gains.DesignResult`, :func:`~ptirl.design.certificates.certify` →
  :class:`~ptirl.design.certificates.Certificate`; the design itself is
  :func:`ptirl.design.design` (the function is not re-exported here: ``ptirl.design`` is
  its package);
* the game: :class:`~ptirl.game.Game`, :func:`~ptirl.game.saddle_policies`,
  :func:`~ptirl.game.running_cost`;
* bases (``φ(0) = 0``): :class:`~ptirl.basis.base.Basis`,
  :class:`~ptirl.basis.polynomial.PolynomialBasis`, :class:`~ptirl.basis.power.PowerBasis`,
  :class:`~ptirl.basis.rbf.RBFBasis`, :class:`~ptirl.basis.base.ConcatBasis`;
* the learner: :class:`~ptirl.learner.controller.IRLController` (``init`` / ``step``),
  :class:`~ptirl.learner.controller.ControllerState`,
  :class:`~ptirl.learner.controller.ControllerOutput`, the critic laws
  :class:`~ptirl.learner.critic.PredefinedTimeCritic`,
  :class:`~ptirl.learner.critic.FixedTimeCritic`,
  :class:`~ptirl.learner.critic.GradientCritic`, and
  :class:`~ptirl.learner.replay.ReplayStack`;
* plants: :class:`~ptirl.plants.base.ControlAffinePlant` (subclass it for your own),
  :class:`~ptirl.plants.manipulator.TwoLinkManipulator`,
  :class:`~ptirl.plants.linear.LinearPlant`,
  :class:`~ptirl.plants.benchmark.VamvoudakisLewis2010`,
  :class:`~ptirl.plants.mjcf.MujocoPlant` (an MJCF model, ``ptirl[mujoco]``),
  :func:`~ptirl.plants.base.load_plant`, :func:`~ptirl.plants.base.validate_plant`;
* signals: :class:`~ptirl.signals.Signal`, :class:`~ptirl.signals.ZeroSignal`,
  :class:`~ptirl.signals.FunctionSignal`, :class:`~ptirl.signals.DecayingMultiSine`,
  :class:`~ptirl.signals.MultiSineProbe`, :class:`~ptirl.signals.PaperAttack`,
  :class:`~ptirl.signals.PaperDisturbance`, :func:`~ptirl.signals.load_signal`;
* simulation: :class:`~ptirl.simulate.Trajectory`; the closed loop itself is
  :func:`ptirl.simulate.simulate` (again the module's name).

The subpackages (``ptirl.design``, ``ptirl.simulate``, ``ptirl.learner``, ``ptirl.results``,
…) are attributes of ``ptirl`` as well, imported on first use.

Nothing heavy is imported by ``import ptirl``: each name above imports its module the first
time it is used (PEP 562), so ``ptirl --version`` and ``ptirl --help`` start without JAX.
float64 holds anyway: :mod:`ptirl._jax` sets ``JAX_ENABLE_X64=1`` before JAX's first import,
or updates ``jax.config`` if JAX was imported before ptirl.

Layers (arrows point downward only):

1. :mod:`ptirl.design` -- offline design formulas (NumPy/SciPy): deadline -> gains, certificates.
2. :mod:`ptirl.game`, :mod:`ptirl.basis`, :mod:`ptirl.learner` -- the game and the learner,
   pure array functions. The learner never sees the plant's drift.
3. :mod:`ptirl.plants`, :mod:`ptirl.signals` -- plant models and exogenous signals.
4. :mod:`ptirl.simulate` -- the compiled float64 JAX simulator.
5. :mod:`ptirl.experiments` -- scenarios and experiments.
6. :mod:`ptirl.cli`, :mod:`ptirl.results`, :mod:`ptirl.plotting` -- the edge.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ptirl._jax import enable_x64

enable_x64()  # before any JAX import, ours or the user's (idempotent; see ptirl._jax)

if TYPE_CHECKING:  # what the lazy names below are, for type checkers and IDEs
    __version__: str
    from ptirl import basis as basis
    from ptirl import design as design
    from ptirl import experiments as experiments
    from ptirl import game as game
    from ptirl import learner as learner
    from ptirl import plants as plants
    from ptirl import plotting as plotting
    from ptirl import results as results
    from ptirl import signals as signals
    from ptirl import simulate as simulate
    from ptirl import warmstart as warmstart
    from ptirl.basis import Basis, ConcatBasis, PolynomialBasis, PowerBasis, RBFBasis
    from ptirl.design import (
        Certificate,
        DesignParameters,
        DesignResult,
        certify,
        load_design_parameters,
    )
    from ptirl.experiments.runner import (
        PreparedScenario,
        RunInterrupted,
        RunResult,
        ScenarioError,
        check_scenario,
        prepare_scenario,
        run_prepared,
        run_scenario,
    )
    from ptirl.experiments.runner import prepare_scenario as prepare
    from ptirl.experiments.runner import run_scenario as run
    from ptirl.experiments.scenario import (
        BUILTIN,
        Scenario,
        load_scenario,
        scenario_to_toml,
        validate_scenario,
    )
    from ptirl.experiments.sweep import SweepResult, SweepSpec, load_sweep, run_sweep
    from ptirl.game import Game, running_cost, saddle_policies
    from ptirl.learner import (
        ControllerOutput,
        ControllerState,
        FixedTimeCritic,
        GradientCritic,
        IRLController,
        PredefinedTimeCritic,
        ReplayStack,
    )
    from ptirl.plants import (
        ControlAffinePlant,
        LinearPlant,
        MujocoPlant,
        TwoLinkManipulator,
        VamvoudakisLewis2010,
        load_plant,
        validate_plant,
    )
    from ptirl.signals import (
        DecayingMultiSine,
        FunctionSignal,
        MultiSineProbe,
        PaperAttack,
        PaperDisturbance,
        Signal,
        ZeroSignal,
        load_signal,
    )
    from ptirl.simulate import Trajectory


def _from(module: str, *names: str) -> dict[str, tuple[str, str]]:
    return {name: (module, name) for name in names}


#: Public name -> (module, attribute in it), imported on first access.
_LAZY: dict[str, tuple[str, str]] = {
    **_from(
        "ptirl.experiments.scenario",
        "BUILTIN",
        "Scenario",
        "load_scenario",
        "scenario_to_toml",
        "validate_scenario",
    ),
    **_from(
        "ptirl.experiments.runner",
        "PreparedScenario",
        "RunInterrupted",
        "RunResult",
        "ScenarioError",
        "check_scenario",
        "prepare_scenario",
        "run_prepared",
        "run_scenario",
    ),
    "prepare": ("ptirl.experiments.runner", "prepare_scenario"),
    "run": ("ptirl.experiments.runner", "run_scenario"),
    **_from("ptirl.experiments.sweep", "SweepResult", "SweepSpec", "load_sweep", "run_sweep"),
    **_from(
        "ptirl.design",
        "Certificate",
        "DesignParameters",
        "DesignResult",
        "certify",
        "load_design_parameters",
    ),
    **_from("ptirl.game", "Game", "running_cost", "saddle_policies"),
    **_from("ptirl.basis", "Basis", "ConcatBasis", "PolynomialBasis", "PowerBasis", "RBFBasis"),
    **_from(
        "ptirl.learner",
        "ControllerOutput",
        "ControllerState",
        "FixedTimeCritic",
        "GradientCritic",
        "IRLController",
        "PredefinedTimeCritic",
        "ReplayStack",
    ),
    **_from(
        "ptirl.plants",
        "ControlAffinePlant",
        "LinearPlant",
        "MujocoPlant",
        "TwoLinkManipulator",
        "VamvoudakisLewis2010",
        "load_plant",
        "validate_plant",
    ),
    **_from(
        "ptirl.signals",
        "DecayingMultiSine",
        "FunctionSignal",
        "MultiSineProbe",
        "PaperAttack",
        "PaperDisturbance",
        "Signal",
        "ZeroSignal",
        "load_signal",
    ),
    **_from("ptirl.simulate", "Trajectory"),
}

#: Subpackages and modules reachable as ``ptirl.NAME`` without importing them first.
_SUBMODULES = (
    "basis",
    "design",
    "experiments",
    "game",
    "learner",
    "plants",
    "plotting",
    "results",
    "signals",
    "simulate",
    "warmstart",
)

__all__ = [
    "BUILTIN",
    "Basis",
    "Certificate",
    "ConcatBasis",
    "ControlAffinePlant",
    "ControllerOutput",
    "ControllerState",
    "DecayingMultiSine",
    "DesignParameters",
    "DesignResult",
    "FixedTimeCritic",
    "FunctionSignal",
    "Game",
    "GradientCritic",
    "IRLController",
    "LinearPlant",
    "MujocoPlant",
    "MultiSineProbe",
    "PaperAttack",
    "PaperDisturbance",
    "PolynomialBasis",
    "PowerBasis",
    "PredefinedTimeCritic",
    "PreparedScenario",
    "RBFBasis",
    "ReplayStack",
    "RunInterrupted",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "Signal",
    "SweepResult",
    "SweepSpec",
    "Trajectory",
    "TwoLinkManipulator",
    "VamvoudakisLewis2010",
    "ZeroSignal",
    "__version__",
    "certify",
    "check_scenario",
    "load_design_parameters",
    "load_plant",
    "load_scenario",
    "load_signal",
    "load_sweep",
    "prepare",
    "prepare_scenario",
    "run",
    "run_prepared",
    "run_scenario",
    "run_sweep",
    "running_cost",
    "saddle_policies",
    "scenario_to_toml",
    "validate_plant",
    "validate_scenario",
]


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ptirl")
    except PackageNotFoundError:  # running from a source tree without installation
        return "0.0.0+unknown"


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use (PEP 562) and keep the value."""
    if name == "__version__":  # package metadata: read on first use, like the rest
        value: Any = _version()
    elif name in _LAZY:
        module, attribute = _LAZY[name]
        value = getattr(importlib.import_module(module), attribute)
    elif name in _SUBMODULES:
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The public names and subpackages, imported or not (for ``dir`` and completion)."""
    return sorted({*__all__, *_SUBMODULES, *(n for n in globals() if n.startswith("__"))})
