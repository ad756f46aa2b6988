"""ptirl: predefined-time resilient integral reinforcement learning.

Layers (arrows point downward only):

1. :mod:`ptirl.design` -- offline design formulas (NumPy/SciPy): deadline -> gains, certificates.
2. :mod:`ptirl.game`, :mod:`ptirl.basis`, :mod:`ptirl.learner` -- the game and the learner,
   pure array functions. The learner never sees the plant's drift.
3. :mod:`ptirl.plants`, :mod:`ptirl.signals` -- plant models and exogenous signals.
4. :mod:`ptirl.simulate` -- the compiled float64 JAX simulator.
5. :mod:`ptirl.experiments` -- scenarios and experiments.
6. :mod:`ptirl.cli`, :mod:`ptirl.results`, :mod:`ptirl.plotting` -- the edge.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ptirl")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
