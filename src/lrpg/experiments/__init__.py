"""The paper's experiments: configs, runs, sweeps, the evaluation protocol and the report.

* :mod:`~lrpg.experiments.paper` -- the paper's facts: environments, kernel sizes, conditions,
  methods, table columns and layouts (the one place they live).
* :mod:`~lrpg.experiments.config` -- Tables 3 and 6 and the continuous-control tables
  (``configs/*.yaml``), presets (``paper``, ``converged``, ``quick``, ...), overrides, strict
  validation.
* :mod:`~lrpg.experiments.run_config` -- the run config, typed (``RunConfig``), and its YAML.
* :mod:`~lrpg.experiments.sb3_arguments` -- the hyperparameters a config may give, read from
  the SB3 classes' signatures (schedules, action noise).
* :mod:`~lrpg.experiments.methods` -- method names -> algorithm classes and robustness settings.
* :mod:`~lrpg.experiments.rundir` -- atomic run directories with completion markers.
* :mod:`~lrpg.experiments.train` -- one run: build, train, save, evaluate.
* :mod:`~lrpg.experiments.protocol` -- the evaluation protocol of Section 6 / Appendix C.
* :mod:`~lrpg.experiments.runner` -- sweeps on a local process pool or Ray, resumable.
* :mod:`~lrpg.experiments.reevaluate` -- trained runs scored again under a changed protocol,
  into another directory (``lrpg reevaluate``).
* :mod:`~lrpg.experiments.report` -- the paper's tables (Markdown, LaTeX, CSV) and plots: a
  package with one module per job (loading, statistics, plateau, render, plots, build).
"""
