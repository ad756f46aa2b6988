"""Layer 5: scenarios and experiments (only the command line imports this package).

* :mod:`~ptirl.experiments.scenario` -- the scenario schema (TOML) and the built-in scenarios;
* :mod:`~ptirl.experiments.protocol` -- the data bank and offline policy iteration;
* :mod:`~ptirl.experiments.runner` -- one scenario end to end, with its metrics;
* :mod:`~ptirl.experiments.batch` -- many closed-loop runs in one compiled call;
* :mod:`~ptirl.experiments.sweep` -- sweeps over deadlines, initial states and methods;
* the paper's experiment and its claims are a study: :mod:`ptirl.studies.paper`.
"""
