"""Plant models ``ẋ = f(x) + g(x)(u + a) + k(x) d`` (``eq:plant``).

Only :mod:`ptirl.simulate` may evaluate a plant's drift; the learner never imports this
package.
"""

from ptirl.plants.base import ControlAffinePlant, load_plant, validate_plant
from ptirl.plants.benchmark import VamvoudakisLewis2010
from ptirl.plants.linear import LinearPlant
from ptirl.plants.manipulator import TwoLinkManipulator
from ptirl.plants.mjcf import MujocoPlant

__all__ = [
    "ControlAffinePlant",
    "LinearPlant",
    "MujocoPlant",
    "TwoLinkManipulator",
    "VamvoudakisLewis2010",
    "load_plant",
    "validate_plant",
]
