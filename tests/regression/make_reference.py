"""Write the reference results that ``tests/test_regression.py`` pins.

Run from the repository root with the code whose behaviour is to be pinned:

    python tests/regression/make_reference.py

The file holds, for fixed seeds, both algorithms' snapshot parameters and
learning curves on the DC motor, an LQR-seeded run, a run on the two-input
problem and the outputs of a short ``lqrl reproduce``.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

import lqrl

HERE = Path(__file__).resolve().parent
DURATION = 20.0


def cases() -> dict[str, tuple]:
    """Name -> (problem, learner factory, seed) of every pinned learning run."""
    dc = lqrl.dc_motor_problem()
    two = lqrl.get_problem("two_inertia")
    small = lqrl.LSPIConfig(sizes=(4, 4, 4), n_samples=120)
    return {
        "dc_online_s0": (dc, lambda: lqrl.OnlineLSPI(dc), 0),
        "dc_online_s7": (dc, lambda: lqrl.OnlineLSPI(dc), 7),
        "dc_monotone_s0": (dc, lambda: lqrl.MonotoneOnlineLSPI(dc), 0),
        "dc_monotone_s7": (dc, lambda: lqrl.MonotoneOnlineLSPI(dc), 7),
        "dc_monotone_lqr_s3": (dc, lambda: lqrl.MonotoneOnlineLSPI(
            dc, lqrl.LSPIConfig(init="lqr")), 3),
        "dc_online_python_s1": (dc, lambda: lqrl.OnlineLSPI(
            dc, lqrl.LSPIConfig(compiled=False)), 1),
        "two_monotone_s2": (two, lambda: lqrl.MonotoneOnlineLSPI(two, small), 2),
        "two_online_s2": (two, lambda: lqrl.OnlineLSPI(two, small), 2),
    }


def main() -> None:
    arrays: dict[str, np.ndarray] = {}
    for name, (problem, make, seed) in cases().items():
        result = make().learn(DURATION, seed=seed)
        times, scores = lqrl.learning_curve(problem, result)
        arrays[f"{name}/params"] = result.params
        arrays[f"{name}/times"] = times
        arrays[f"{name}/scores"] = scores
        print(name, scores[-1])
    np.savez_compressed(HERE / "reference.npz", **arrays)
    from lqrl.reproduction import ReproduceConfig, reproduce

    out = Path(tempfile.mkdtemp()) / "r"
    reproduce(ReproduceConfig(runs=2, duration=10.0), out, workers=1, progress=False)
    shutil.copy(out / "curves.csv", HERE / "reproduce_curves.csv")
    summary = json.loads((out / "summary.json").read_text())
    (HERE / "reproduce_summary.json").write_text(json.dumps(summary, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
