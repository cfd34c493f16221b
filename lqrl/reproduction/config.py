"""The settings that define a reproduction, and the seed of every run.

A reproduction is fully determined by :class:`ReproduceConfig`: the learner
variants, the number of runs, the simulated duration, the root seed, the plant,
the learner's settings and the lqrl version. Everything else (workers,
executor, machine) only changes how fast the results come, never what they are.

Variants
--------
:data:`VARIANTS` lists the learners a reproduction can compare, in a fixed
canonical order: ``monotone`` (Algorithm 2, online LSPI with monotone
policies), ``online`` (Algorithm 1, the original online LSPI) and
``monotone-lqr-init`` (Algorithm 2 started from the saturated discounted-LQR
policy, ``LSPIConfig(init="lqr")``; see :mod:`lqrl.learning.seeding`). A config keeps
its variants in that canonical order whatever order they were given in, so
the output files, ``config.json`` and the seeds never depend on how the
option was typed. The default is the paper's pair ``monotone, online``.

Seed scheme
-----------
Variant ``k`` of :data:`VARIANTS` (``monotone`` = 0, ``online`` = 1,
``monotone-lqr-init`` = 2) gets the child ``numpy.random.SeedSequence(seed)
.spawn(len(VARIANTS))[k]``, whose spawn key is ``(k,)`` however many children
are spawned -- so adding a variant left the seeds of ``monotone`` and
``online`` as they were when only those two existed. Each child's
``.spawn(runs)`` gives one sequence per run. Run ``i`` of variant ``k``
therefore has ``spawn_key == (k, i)`` and depends only on ``(seed, variant,
i)`` -- not on the worker, the number of workers, the executor, the other
variants run alongside it, nor even on ``runs``.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from lqrl._validation import check_int, fail
from lqrl.learning.config import LSPIConfig
from lqrl.training import TrainConfig, plant_identity

__all__ = ["DEFAULT_VARIANTS", "FORMAT_VERSION", "MAX_RUNS", "VARIANTS", "ReproduceConfig",
           "parse_variants", "run_seeds", "variant_algorithm"]

#: Most runs per variant a reproduction accepts (refused before anything is
#: allocated or written; the paper has 20).
MAX_RUNS: int = 10_000

#: Version of the on-disk layout (``config.json``, ``runs/*.json``, ``summary.json``).
FORMAT_VERSION: int = 1

#: Every learner variant, in the canonical order that also numbers their seeds.
VARIANTS: tuple[str, ...] = ("monotone", "online", "monotone-lqr-init")
#: The variants run by default: the paper's comparison.
DEFAULT_VARIANTS: tuple[str, ...] = ("monotone", "online")
#: The algorithm (:data:`lqrl.training.ALGORITHMS`) and ``LSPIConfig.init`` of each variant.
_VARIANT_SETTINGS: dict[str, tuple[str, str]] = {
    "monotone": ("monotone", "zero"),
    "online": ("online", "zero"),
    "monotone-lqr-init": ("monotone", "lqr"),
}


def variant_algorithm(variant: str) -> str:
    """The learning algorithm of ``variant``: ``"monotone"`` or ``"online"``."""
    if variant not in _VARIANT_SETTINGS:
        raise fail("variant", f"one of {', '.join(VARIANTS)}", variant)
    return _VARIANT_SETTINGS[variant][0]


def parse_variants(value: str | Sequence[str]) -> tuple[str, ...]:
    """Validate learner variants and put them in canonical order.

    Parameters
    ----------
    value : str or sequence of str
        Variant names, or one comma-separated string of them
        (``"monotone,online,monotone-lqr-init"``); spaces around names are
        ignored.

    Returns
    -------
    tuple of str
        The variants in the order of :data:`VARIANTS`.

    Raises
    ------
    InvalidParameterError
        No name, an empty, unknown or repeated name; the message lists the
        valid names.
    """
    valid = ", ".join(VARIANTS)
    if isinstance(value, str):
        names = [v.strip() for v in value.split(",")]
    elif isinstance(value, Sequence) and all(isinstance(v, str) for v in value):
        names = [v.strip() for v in value]
    else:
        raise fail("variants", f"a comma-separated list of {valid}", value)
    if not names or names == [""]:
        raise fail("variants", f"at least one of {valid}", ",".join(names))
    for name in names:
        if name not in _VARIANT_SETTINGS:
            raise fail("variants", f"names from {valid} (comma-separated)", name)
    repeated = sorted({n for n in names if names.count(n) > 1}, key=VARIANTS.index)
    if repeated:
        raise fail("variants", f"each variant at most once (of {valid})", ",".join(names))
    return tuple(v for v in VARIANTS if v in names)


def _lqrl_version() -> str:
    from lqrl import __version__

    return __version__


@dataclass(frozen=True)
class ReproduceConfig:
    """Settings of ``lqrl reproduce``; the defaults are the paper's (Sec. IV).

    Attributes
    ----------
    runs : int
        Independent runs per variant (20).
    duration : float
        Simulated learning time of each run in seconds (600).
    seed : int
        Root seed of the :class:`numpy.random.SeedSequence` tree (see the module
        docstring).
    plant : str
        Plant specification: ``"problem"`` (the problem's own plant), ``"linear"``
        (its linear model) or ``"fmu:PATH"`` (see :func:`lqrl.plants.spec.make_plant`).
    problem : str
        The benchmark problem (:mod:`lqrl.problems.registry`); the paper's DC motor
        by default. Use its recommended ``lspi`` (:meth:`ReproduceConfig.for_problem`).
    lspi : LSPIConfig
        The learners' settings, shared by every variant; its ``init`` must be
        ``"zero"`` (the ``monotone-lqr-init`` variant sets ``init="lqr"``).
    eval_tol : float
        Truncation tolerance of the score (0.1).
    variants : str or sequence of str
        The learner variants to run (see the module docstring); default
        ``("monotone", "online")``. Stored as a tuple in canonical order.
    """

    runs: int = 20
    duration: float = 600.0
    seed: int = 0
    plant: str = "problem"
    lspi: LSPIConfig = field(default_factory=LSPIConfig)
    eval_tol: float = 0.1
    variants: tuple[str, ...] = DEFAULT_VARIANTS
    problem: str = "dc_motor"

    @classmethod
    def for_problem(cls, problem: str, **settings: Any) -> ReproduceConfig:
        """The configuration for the registry problem ``problem`` with its
        recommended learner settings (``settings`` override any other field).

        Parameters
        ----------
        problem : str
            A registry problem's name.
        **settings
            Any other field of :class:`ReproduceConfig`.

        """
        from lqrl.problems.registry import get_entry

        settings.setdefault("lspi", get_entry(problem).recommended_config())
        return cls(problem=problem, **settings)

    def __post_init__(self) -> None:
        object.__setattr__(self, "variants", parse_variants(self.variants))
        check_int("runs", self.runs, 1)
        if self.runs > MAX_RUNS:
            raise fail("runs", f"an integer <= {MAX_RUNS}", self.runs)
        if not isinstance(self.plant, str) or not self.plant:
            raise fail("plant", "'linear' or 'fmu:PATH'", self.plant)
        if not isinstance(self.lspi, LSPIConfig):
            raise fail("lspi", "an lqrl.LSPIConfig", type(self.lspi).__name__)
        if self.lspi.init != "zero":
            raise fail("lspi.init", "'zero' (an LQR-seeded start is the variant "
                       "monotone-lqr-init)", self.lspi.init)
        # duration, seed, eval_tol and the duration-vs-trial check are TrainConfig's
        train = self.train_config(self.variants[0])
        object.__setattr__(self, "duration", float(train.duration))

    def train_config(self, variant: str) -> TrainConfig:
        """The :class:`~lqrl.training.TrainConfig` of one run of ``variant``.

        ``monotone`` and ``online`` use :attr:`lspi` as it is;
        ``monotone-lqr-init`` uses it with ``init="lqr"``.
        """
        algorithm = variant_algorithm(variant)
        init = _VARIANT_SETTINGS[variant][1]
        lspi = self.lspi if init == self.lspi.init else replace(self.lspi, init=init)
        return TrainConfig(algorithm=algorithm, duration=self.duration, seed=self.seed,
                           lspi=lspi, eval_tol=self.eval_tol, problem=self.problem,
                           plant=self.plant)

    @property
    def algorithms(self) -> tuple[str, ...]:
        """Alias of :attr:`variants` (the names used in the run files and outputs)."""
        return self.variants

    @property
    def total_runs(self) -> int:
        """Runs of the whole reproduction: ``runs`` per variant."""
        return self.runs * len(self.variants)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form, as stored in ``config.json``.

        With an FMU plant it also holds ``plant_sha256``, the SHA-256 of the FMU
        file, so resuming with another file at the same path is refused.
        """
        out = {
            "format": FORMAT_VERSION,
            "lqrl_version": _lqrl_version(),
            "variants": list(self.variants),
            "runs": self.runs,
            "duration": self.duration,
            "seed": self.seed,
            "plant": self.plant,
            "problem": self.problem,
            "eval_tol": self.eval_tol,
            "lspi": self.lspi.to_dict(),
        }
        if self.plant.startswith("fmu:"):
            out["plant_sha256"] = _fmu_sha256(self.plant)
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ReproduceConfig:
        """Inverse of :meth:`to_dict` (the bookkeeping keys are ignored).

        Parameters
        ----------
        data : dict
            A ``config.json``'s content.

        """
        data = _upgrade(data)
        lspi = LSPIConfig.from_dict(data.get("lspi", {}))
        names = {f.name for f in fields(cls)} - {"lspi"}
        kwargs = {k: v for k, v in data.items() if k in names}
        return cls(lspi=lspi, **kwargs)

    def differences(self, stored: dict[str, Any]) -> list[str]:
        """Settings where ``stored`` (a ``config.json``) differs from this config.

        Returns
        -------
        list of str
            One ``"name: here X, on disk Y"`` entry per differing setting
            (``lspi.*`` settings are compared one by one); empty if they agree.
        """
        from lqrl.plants.spec import same_plant
        from lqrl.problems.registry import PROBLEMS

        mine = _flatten(json.loads(json.dumps(self.to_dict())))
        theirs = _flatten(_upgrade(stored)) if isinstance(stored, dict) else {}
        out = []
        for key in sorted(mine.keys() | theirs.keys()):
            a, b = mine.get(key, "<missing>"), theirs.get(key, "<missing>")
            if key == "plant" and isinstance(b, str) and self.problem in PROBLEMS and \
                    same_plant(a, b, PROBLEMS[self.problem].problem()):
                continue             # "linear" and "problem" of a problem without plant_factory
            if a != b:
                out.append(f"{key}: here {a!r}, on disk {b!r}")
        return out


def _fmu_sha256(spec: str) -> str | None:
    """SHA-256 of the FMU file of ``spec`` (None if it cannot be read)."""
    from lqrl.plants.spec import parse_fmu_spec

    try:
        path = Path(parse_fmu_spec(spec)[0])
        st = path.stat()
    except (OSError, ValueError):
        return None
    return _hash_file(str(path), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=16)
def _hash_file(path: str, mtime_ns: int, size: int) -> str | None:
    """Cached by modification time and size: ``to_dict`` runs once per task."""
    try:
        return plant_identity(f"fmu:{path}")["sha256"]
    except ValueError:
        return None


def _upgrade(data: dict[str, Any]) -> dict[str, Any]:
    """A ``config.json`` written before variants existed: its ``algorithms`` key
    (always ``["monotone", "online"]``) read as ``variants``."""
    if "variants" not in data and "algorithms" in data:
        data = {("variants" if k == "algorithms" else k): v for k, v in data.items()}
    if "problem" not in data:           # written before problems could be chosen
        data = {**data, "problem": "dc_motor"}
    return data


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def run_seeds(seed: int, runs: int, variants: str | Sequence[str] = VARIANTS
              ) -> dict[tuple[str, int], np.random.SeedSequence]:
    """The seed sequence of every ``(variant, run)``, by the module's scheme.

    Parameters
    ----------
    seed : int
        Root seed.
    runs : int
        Runs per variant.
    variants : str or sequence of str
        The variants wanted (default all of :data:`VARIANTS`); a variant's
        seeds do not depend on which others are listed.

    Returns
    -------
    dict
        ``{(variant, run): SeedSequence}`` with ``spawn_key == (k, run)``, ``k``
        the variant's index in :data:`VARIANTS`.
    """
    seed = check_int("seed", seed, 0)
    runs = check_int("runs", runs, 1)
    wanted = parse_variants(variants)
    children = np.random.SeedSequence(seed).spawn(len(VARIANTS))
    return {(name, i): s for name, child in zip(VARIANTS, children) if name in wanted
            for i, s in enumerate(child.spawn(runs))}
