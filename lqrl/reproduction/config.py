"""The settings that define a reproduction, and the seed of every run.

A reproduction is fully determined by :class:`ReproduceConfig`: the number of
runs, the simulated duration, the root seed, the plant, the learner's settings
and the lqrl version. Everything else (workers, executor, machine) only changes
how fast the results come, never what they are.

Seed scheme
-----------
``numpy.random.SeedSequence(seed).spawn(2)`` gives one child per algorithm, in
the fixed order of :data:`lqrl.experiments.ALGORITHMS` (``monotone`` = 0,
``online`` = 1); each child's ``.spawn(runs)`` gives one sequence per run. Run
``i`` of algorithm ``a`` therefore has ``spawn_key == (a, i)`` and depends only
on ``(seed, algorithm, i)`` -- not on the worker, the number of workers, the
executor, nor even on ``runs``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from lqrl._validation import check_int, fail
from lqrl.experiments import ALGORITHMS, TrainConfig
from lqrl.online import LSPIConfig

__all__ = ["FORMAT_VERSION", "ReproduceConfig", "run_seeds"]

#: Version of the on-disk layout (``config.json``, ``runs/*.json``, ``summary.json``).
FORMAT_VERSION: int = 1


def _lqrl_version() -> str:
    from lqrl import __version__

    return __version__


@dataclass(frozen=True)
class ReproduceConfig:
    """Settings of ``lqrl reproduce``; the defaults are the paper's (Sec. IV).

    Attributes
    ----------
    runs : int
        Independent runs per algorithm (20).
    duration : float
        Simulated learning time of each run in seconds (600).
    seed : int
        Root seed of the :class:`numpy.random.SeedSequence` tree (see the module
        docstring).
    plant : str
        Plant specification, ``"linear"`` or ``"fmu:PATH"`` (see
        :func:`lqrl.plants.spec.make_plant`).
    lspi : LSPIConfig
        The learners' settings.
    eval_tol : float
        Truncation tolerance of the score (0.1).
    """

    runs: int = 20
    duration: float = 600.0
    seed: int = 0
    plant: str = "linear"
    lspi: LSPIConfig = field(default_factory=LSPIConfig)
    eval_tol: float = 0.1

    def __post_init__(self) -> None:
        check_int("runs", self.runs, 1)
        if not isinstance(self.plant, str) or not self.plant:
            raise fail("plant", "'linear' or 'fmu:PATH'", self.plant)
        if not isinstance(self.lspi, LSPIConfig):
            raise fail("lspi", "an lqrl.LSPIConfig", type(self.lspi).__name__)
        # duration, seed, eval_tol and the duration-vs-trial check are TrainConfig's
        train = self.train_config(ALGORITHMS[0])
        object.__setattr__(self, "duration", float(train.duration))

    def train_config(self, algorithm: str) -> TrainConfig:
        """The :class:`~lqrl.experiments.TrainConfig` of one run of ``algorithm``."""
        return TrainConfig(algorithm=algorithm, duration=self.duration, seed=self.seed,
                           lspi=self.lspi, eval_tol=self.eval_tol)

    @property
    def algorithms(self) -> tuple[str, ...]:
        """The algorithms compared, in seed-scheme order."""
        return ALGORITHMS

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form, as stored in ``config.json``."""
        return {
            "format": FORMAT_VERSION,
            "lqrl_version": _lqrl_version(),
            "algorithms": list(ALGORITHMS),
            "runs": self.runs,
            "duration": self.duration,
            "seed": self.seed,
            "plant": self.plant,
            "eval_tol": self.eval_tol,
            "lspi": self.lspi.to_dict(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ReproduceConfig:
        """Inverse of :meth:`to_dict` (the bookkeeping keys are ignored)."""
        lspi = dict(data.get("lspi", {}))
        if "sizes" in lspi:
            lspi["sizes"] = tuple(lspi["sizes"])
        names = {f.name for f in fields(cls)} - {"lspi"}
        kwargs = {k: v for k, v in data.items() if k in names}
        return cls(lspi=LSPIConfig(**lspi), **kwargs)

    def differences(self, stored: dict[str, Any]) -> list[str]:
        """Settings where ``stored`` (a ``config.json``) differs from this config.

        Returns
        -------
        list of str
            One ``"name: here X, on disk Y"`` entry per differing setting
            (``lspi.*`` settings are compared one by one); empty if they agree.
        """
        mine = _flatten(json.loads(json.dumps(self.to_dict())))
        theirs = _flatten(stored) if isinstance(stored, dict) else {}
        out = []
        for key in sorted(mine.keys() | theirs.keys()):
            a, b = mine.get(key, "<missing>"), theirs.get(key, "<missing>")
            if a != b:
                out.append(f"{key}: here {a!r}, on disk {b!r}")
        return out


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def run_seeds(seed: int, runs: int) -> dict[tuple[str, int], np.random.SeedSequence]:
    """The seed sequence of every ``(algorithm, run)``, by the module's scheme.

    Parameters
    ----------
    seed : int
        Root seed.
    runs : int
        Runs per algorithm.

    Returns
    -------
    dict
        ``{(algorithm, run): SeedSequence}`` with ``spawn_key == (a, run)``.
    """
    seed = check_int("seed", seed, 0)
    runs = check_int("runs", runs, 1)
    children = np.random.SeedSequence(seed).spawn(len(ALGORITHMS))
    return {(alg, i): s for alg, child in zip(ALGORITHMS, children)
            for i, s in enumerate(child.spawn(runs))}
