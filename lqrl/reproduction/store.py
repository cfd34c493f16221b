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

import json
import os
from pathlib import Path
from typing import Any

from lqrl.errors import ResultsError
from lqrl.io.atomic import atomic_write_text
from lqrl.reproduction.config import ReproduceConfig

__all__ = ["ResultsStore"]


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
        """Create the directory and write ``config.json``."""
        self.runs_dir.mkdir(parents=True, exist_ok=True)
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
        if rec["algorithm"] != algorithm or rec["run"] != run:
            raise ResultsError(f"{path}: expected run {algorithm} {run}, got "
                               f"{rec['algorithm']} {rec['run']}")
        version = config.to_dict()["lqrl_version"]
        if rec["lqrl_version"] != version:
            raise ResultsError(f"{path}: expected a run by lqrl {version}, got one by lqrl "
                               f"{rec['lqrl_version']} (install the same lqrl on every worker)")
        return rec

    def load_runs(self, config: ReproduceConfig) -> dict[str, list[dict[str, Any]]]:
        """Every run record of ``config``, per variant (canonical order), in run order."""
        return {a: [self.load_run(config, a, i) for i in range(config.runs)]
                for a in config.variants}

    @staticmethod
    def _read_json(path: Path) -> Any:
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ResultsError(f"{path}: expected a JSON file, got an unreadable one: "
                               f"{exc}") from exc
