"""Reproduction of the paper's Section IV: many independent runs of both
algorithms (or of the learner variants chosen, :data:`VARIANTS`), on a local
process pool or a Dask cluster, resumable, with the paper's figures and a report.

Modules, one responsibility each:

- :mod:`~lqrl.reproduction.config` -- the settings that define the results (the
  variants among them), and the seed of every run;
- :mod:`~lqrl.reproduction.runner` -- the worker function and the executors;
- :mod:`~lqrl.reproduction.store` -- the results directory (atomic files);
- :mod:`~lqrl.reproduction.stats` -- confidence intervals, times to convergence,
  ``summary.json``'s per-variant content;
- :mod:`~lqrl.reproduction.outputs` -- ``curves.csv``, ``summary.json``, figures;
- :mod:`~lqrl.reproduction.report` -- ``report.md`` beside the paper;
- :mod:`~lqrl.reproduction.pipeline` -- :func:`reproduce`, which ties them together.

Example
-------
>>> from lqrl.reproduction import ReproduceConfig, reproduce
>>> result = reproduce(ReproduceConfig(runs=3, duration=30.0), "results/small")  # doctest: +SKIP
"""

from lqrl._lazy import lazy_attributes

_API: dict[str, str] = {
    "DEFAULT_VARIANTS": "lqrl.reproduction.config",
    "VARIANTS": "lqrl.reproduction.config",
    "ReproduceConfig": "lqrl.reproduction.config",
    "run_seeds": "lqrl.reproduction.config",
    "OUTPUT_FILES": "lqrl.reproduction.pipeline",
    "ReproductionResult": "lqrl.reproduction.pipeline",
    "reproduce": "lqrl.reproduction.pipeline",
    "open_executor": "lqrl.reproduction.runner",
    "run_one": "lqrl.reproduction.runner",
    "comparable": "lqrl.reproduction.stats",
    "mean_ci": "lqrl.reproduction.stats",
    "time_to_within": "lqrl.reproduction.stats",
}

__all__ = sorted(_API)

__getattr__, __dir__ = lazy_attributes(__name__, _API)
