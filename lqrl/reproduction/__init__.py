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

from lqrl.reproduction.config import DEFAULT_VARIANTS, VARIANTS, ReproduceConfig, run_seeds
from lqrl.reproduction.pipeline import OUTPUT_FILES, ReproductionResult, reproduce
from lqrl.reproduction.runner import open_executor, run_one
from lqrl.reproduction.stats import comparable, mean_ci, time_to_within

__all__ = [
    "DEFAULT_VARIANTS",
    "OUTPUT_FILES",
    "VARIANTS",
    "ReproduceConfig",
    "ReproductionResult",
    "comparable",
    "mean_ci",
    "open_executor",
    "reproduce",
    "run_one",
    "run_seeds",
    "time_to_within",
]
