"""Layer 2: the learner -- what a real controller has, and nothing more.

The learner is built from measured states, the known input map ``g``, the known
disturbance map ``k``, the cost and the basis. It never imports :mod:`ptirl.plants` or
:mod:`ptirl.simulate`, so it cannot evaluate the plant's drift ``f``
(``tests/test_learner_boundary.py`` checks both the imports and the calls).
"""

from ptirl.learner.controller import ControllerOutput, ControllerState, FlatStep, IRLController
from ptirl.learner.critic import FixedTimeCritic, GradientCritic, PredefinedTimeCritic, prox_step
from ptirl.learner.initial import damping_weights
from ptirl.learner.replay import ReplayStack, informativity, normalize, select_informative
from ptirl.learner.window import WindowState, window_init, window_push

__all__ = [
    "ControllerOutput",
    "ControllerState",
    "FixedTimeCritic",
    "FlatStep",
    "GradientCritic",
    "IRLController",
    "PredefinedTimeCritic",
    "ReplayStack",
    "WindowState",
    "damping_weights",
    "informativity",
    "normalize",
    "prox_step",
    "select_informative",
    "window_init",
    "window_push",
]
