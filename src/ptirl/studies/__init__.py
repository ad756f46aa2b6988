"""Studies: experiments built on ptirl's public API, each a package of its own.

* :mod:`~ptirl.studies.paper` -- the paper's experiment (§VI), its claims and its report
  (``ptirl reproduce``).
"""
