"""``reproduce`` over any registered problem, not only the paper's DC motor."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import matplotlib.image
import numpy as np

from lqrl.cli import main
from lqrl.problems.registry import get_problem


def test_reproduce_two_inertia_writes_every_output(tmp_path: Path, capsys) -> None:
    out = tmp_path / "ti"
    code = main(["reproduce", "--problem", "two_inertia", "--runs", "2", "--duration", "6",
                 "--workers", "1", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    for name in ("curves.csv", "summary.json", "fig1.png", "fig1.pdf", "fig2.png", "fig2.pdf",
                 "report.md", "config.json"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    problem = get_problem("two_inertia")
    assert summary["config"]["problem"] == "two_inertia"
    assert summary["config"]["lspi"]["sizes"] == [5, 5, 5]          # the registry's grid
    assert len(summary["fig2"]["x0"]) == problem.nstates
    with open(out / "curves.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 2 * 3                                   # variants x runs x snaps
    # the reference is the problem's own saturated LQR, not the DC motor's
    assert summary["reference"]["saturated_lqr_score"] > -100
    # Fig. 2: one column per variant and input (2 x 1), five rows of panels; not blank
    img = matplotlib.image.imread(out / "fig2.png")
    assert img.shape[1] > img.shape[0] * 0.5
    assert np.std(img[..., :3]) > 0.05
    assert "not comparable" in (out / "report.md").read_text()
