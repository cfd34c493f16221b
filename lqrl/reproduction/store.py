"""The results directory of a reproduction: its configuration and one file per run.

Layout of ``DIR``::

    config.json                  the settings that define the results
    runs/<variant>-<run>.json    one record per finished run (run as 3 digits),
                                 e.g. runs/monotone-lqr-init-007.json
    curves.csv, summary.json, fig1.*, fig2.*, report.md   (see lqrl.reproduction.outputs)

Every file is written atomically (a temporary file in the same directory, then
:func:`os.replace`), so a killed reproduction leaves only complete files.
"""

from __future__ import annotations

import itertools
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from lqrl.errors import ResultsError
from lqrl.io.atomic import atomic_write_text
from lqrl.reproduction.config import ReproduceConfig
from lqrl.training import remove_stale_temporaries

__all__ = ["OWN_NAMES", "ResultsStore"]

#: Every name a results directory may hold besides hidden temporary files: a
#: non-empty folder holding anything else, or holding these without a
#: ``config.json``, is someone else's and is refused.
OWN_NAMES: frozenset[str] = frozenset({
    "config.json", "runs", "curves.csv", "summary.json", "fig1.png", "fig1.pdf", "fig2.png",
    "fig2.pdf", "report.md"})


def _dumps(data: Any) -> str:
    return json.dumps(data, indent=1, allow_nan=False) + "\n"


class ResultsStore:
    """Reads and writes a reproduction's directory.

    Parameters
    ----------
    root : path
        The output directory (``--out``).
    """

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)
        self.runs_dir = self.root / "runs"
        self.config_path = self.root / "config.json"

    # -- configuration ------------------------------------------------------------
    def run_path(self, algorithm: str, run: int) -> Path:
        """File of one run record."""
        return self.runs_dir / f"{algorithm}-{run:03d}.json"

    def _run_files(self) -> list[Path]:
        return sorted(self.runs_dir.glob("*.json")) if self.runs_dir.is_dir() else []

    def check(self, config: ReproduceConfig, resume: bool) -> None:
        """Refuse a directory that cannot hold this reproduction.

        Without ``resume`` the directory must not hold results yet; with it,
        its ``config.json`` (if any) must equal ``config`` -- the variants
        included: resuming with variants added or removed is refused (the
        safe choice: the finished files would otherwise describe a set of
        runs other than the one asked for); use another directory instead.

        Raises
        ------
        ResultsError
            Naming the directory and, on a mismatch, every differing setting.
        """
        if self.root.exists() and not self.root.is_dir():
            raise ResultsError(f"out: expected a directory, got the file {str(self.root)!r}")
        has_config = self.config_path.is_file()
        # without its config.json a folder is not a results folder, whatever its names:
        # a report.md there is the user's own
        foreign = sorted(p.name for p in self.root.iterdir()
                         if not p.name.startswith(".")
                         and (p.name not in OWN_NAMES or (not has_config and p.name != "runs"))
                         ) if self.root.is_dir() else []
        if foreign:
            shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
            raise ResultsError(f"out: expected an empty directory or an lqrl results "
                               f"directory, got {str(self.root)!r} holding other files "
                               f"({shown}); choose another --out")
        if not resume:
            n = len(self._run_files())
            if has_config or n:
                raise ResultsError(
                    f"out: expected a directory without results, got {str(self.root)!r} holding "
                    f"{'config.json and ' if has_config else ''}{n} run file(s); pass --resume "
                    "to continue it or choose another --out")
            return
        if not has_config:
            if self._run_files():
                raise ResultsError(f"out: {str(self.root)!r} holds run files but no config.json; "
                                   "cannot check them, refusing to resume")
            return
        stored = self._read_json(self.config_path)
        diff = config.differences(stored)
        if diff:
            hint = ""
            if any(d.startswith("variants:") for d in diff):
                hint = ("; the variants cannot change on resume (none is added to or removed "
                        "from a results directory): pass the same --variants, or choose "
                        "another --out for these")
            raise ResultsError(f"resume: {str(self.root)!r} holds results of another "
                               f"configuration; differing settings: {'; '.join(diff)}{hint}")

    def write_config(self, config: ReproduceConfig) -> None:
        """Create the directory and write ``config.json``; remove the temporary files a
        killed reproduction left."""
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        for folder in (self.root, self.runs_dir):
            remove_stale_temporaries(folder)
        atomic_write_text(self.config_path, _dumps(config.to_dict()))

    # -- runs ---------------------------------------------------------------------
    def write_run(self, record: dict[str, Any]) -> Path:
        """Persist one finished run (atomically); returns its path."""
        path = self.run_path(record["algorithm"], int(record["run"]))
        atomic_write_text(path, _dumps(record))
        return path

    def completed(self, config: ReproduceConfig) -> set[tuple[str, int]]:
        """``(variant, run)`` pairs of this config already on disk."""
        wanted = {(a, i) for a in config.variants for i in range(config.runs)}
        return {key for key in wanted if self.run_path(*key).is_file()}

    def load_run(self, config: ReproduceConfig, algorithm: str, run: int) -> dict[str, Any]:
        """Read and check one run record.

        Raises
        ------
        ResultsError
            Missing or corrupt file, or a record of another run or configuration.
        """
        path = self.run_path(algorithm, run)
        if not path.is_file():
            raise ResultsError(f"runs: expected {str(path)!r}, which is missing")
        rec = self._read_json(path)
        need = {"algorithm", "run", "times", "scores", "final_params", "wall_time_s",
                "n_improvements", "qp_solve_ms", "qp_failures", "lqrl_version"}
        if not isinstance(rec, dict) or (missing := sorted(need - rec.keys())):
            raise ResultsError(f"{path}: expected a run record, missing keys "
                               f"{missing if isinstance(rec, dict) else sorted(need)}")
        _check_record(rec, path)
        if rec["algorithm"] != algorithm or rec["run"] != run:
            raise ResultsError(f"{path}: expected run {algorithm} {run}, got "
                               f"{rec['algorithm']} {rec['run']}")
        version = config.to_dict()["lqrl_version"]
        if rec["lqrl_version"] != version:
            raise ResultsError(f"{path}: expected a run by lqrl {version}, got one by lqrl "
                               f"{rec['lqrl_version']} (install the same lqrl on every worker)")
        return rec

    def load_runs(self, config: ReproduceConfig,
                  keys: set[tuple[str, int]] | None = None) -> dict[str, list[dict[str, Any]]]:
        """Every run record of ``config`` (or only those of ``keys``), per variant (canonical
        order), in run order; the records of a variant must share their snapshot times."""
        out: dict[str, list[dict[str, Any]]] = {}
        for a in config.variants:
            runs = [i for i in range(config.runs) if keys is None or (a, i) in keys]
            out[a] = [self.load_run(config, a, i) for i in runs]
            for rec in out[a][1:]:
                if rec["times"] != out[a][0]["times"]:
                    raise ResultsError(
                        f"{self.run_path(a, rec['run'])}: expected the snapshot times of "
                        f"{self.run_path(a, out[a][0]['run']).name} ({len(out[a][0]['times'])} "
                        f"snapshots), got {len(rec['times'])} other ones")
        return out

    @staticmethod
    def _read_json(path: Path) -> Any:
        try:
            return json.loads(path.read_text(encoding="utf-8"), parse_constant=_no_constant)
        except (OSError, ValueError) as exc:
            raise ResultsError(f"{path}: expected a JSON file, got an unreadable one: "
                               f"{exc}") from exc


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON allows (lqrl never writes it)")


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _count(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _numbers(v: Any) -> bool:
    return isinstance(v, list) and all(_number(x) for x in v)


def _check_record(rec: dict[str, Any], path: Path) -> None:
    """Types, lengths and finiteness of a run record's fields."""
    def bad(name: str, expected: str, got: Any) -> ResultsError:
        text = repr(got)
        return ResultsError(f"{path}: {name}: expected {expected}, got "
                            f"{text if len(text) <= 60 else text[:57] + '...'}")

    if not isinstance(rec["algorithm"], str):
        raise bad("algorithm", "a variant name", rec["algorithm"])
    for name in ("run", "n_improvements", "qp_failures"):
        if not _count(rec[name]):
            raise bad(name, "an integer >= 0", rec[name])
    times = rec["times"]
    if not _numbers(times) or not times or any(b <= a for a, b in itertools.pairwise(times)):
        raise bad("times", "increasing finite snapshot times", times)
    for name in ("scores", "scores_plant"):
        if name not in rec:
            continue
        v = rec[name]
        if not _numbers(v):
            raise bad(name, "a list of finite numbers", v)
        if len(v) != len(times):
            raise bad(name, f"one score per snapshot ({len(times)})", f"{len(v)} scores")
    if not _numbers(rec["qp_solve_ms"]):
        raise bad("qp_solve_ms", "a list of finite numbers", rec["qp_solve_ms"])
    try:
        params = np.asarray(rec["final_params"], dtype=float)
    except (TypeError, ValueError):
        params = np.full(1, np.nan)
    if not params.size or not np.all(np.isfinite(params)) or isinstance(rec["final_params"],
                                                                         (str, bool)):
        raise bad("final_params", "the policy parameters (finite numbers)", rec["final_params"])
    if not _number(rec["wall_time_s"]) or rec["wall_time_s"] < 0:
        raise bad("wall_time_s", "a finite number >= 0", rec["wall_time_s"])
