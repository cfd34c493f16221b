"""The ``lqrl-file-schema`` directive: the tables of ``curve.csv`` and ``run.json``
generated from what :func:`lqrl.training.write_run` writes.

At build time a few short runs are written (monotone on a plant other than
the model, scored on both; the original algorithm, asynchronous); every column
and key found in their files is listed with an example value and its meaning
from :data:`lqrl.training.CURVE_COLUMNS`, :data:`~lqrl.training.RUN_JSON_FIELDS`,
:data:`~lqrl.training.QP_FIELDS` and :data:`~lqrl.training.TIMING_FIELDS`. A
key the writer writes without a description, or a description of a key no
run writes, is a build warning (and warnings are errors).
"""

from __future__ import annotations

import csv
import functools
import json
import tempfile
from pathlib import Path
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective

logger = logging.getLogger(__name__)


@functools.cache
def _files() -> dict[str, Any]:
    """``curve.csv`` header and ``run.json`` of the sample runs."""
    import control
    import numpy as np

    import lqrl
    from lqrl.plants.linear import LinearPlant
    from lqrl.training import TrainConfig, run_experiment, write_run

    problem = lqrl.dc_motor_problem()
    heavier = control.ss(problem.A, problem.B * 0.5, np.eye(2), np.zeros((2, 1)), problem.dt)
    plant = LinearPlant(heavier, problem.state_low, problem.state_high,
                        problem.input_low, problem.input_high)
    runs = {
        "monotone": run_experiment(TrainConfig(duration=3.0, score_on="both"), problem, plant),
        "online": run_experiment(TrainConfig(algorithm="online", duration=3.0,
                                             asynchronous=True), problem),
    }
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, result in runs.items():
            folder = write_run(result, Path(tmp) / name)
            with open(folder / "curve.csv", newline="") as f:
                out[f"{name}/curve"] = next(csv.reader(f))
            out[f"{name}/run"] = json.loads((folder / "run.json").read_text())
    return out


def _short(value: Any) -> str:
    text = json.dumps(value)
    return f"`{text}`" if len(text) <= 40 else f"`{text[:37]}...`"


class FileSchema(SphinxDirective):
    """``lqrl-file-schema`` with one argument: ``curve.csv``, ``run.json``, ``qp`` or
    ``timing``."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        from lqrl import training

        files, which = _files(), self.arguments[0]
        if which == "curve.csv":
            described = training.CURVE_COLUMNS
            found = {c: None for name in ("monotone", "online") for c in files[f"{name}/curve"]}
            rows = [f"| `{k}` | {described.get(k, '')} |" for k in found]
            header = ["| column | meaning |", "| --- | --- |"]
        else:
            described, key = {"run.json": (training.RUN_JSON_FIELDS, None),
                              "qp": (training.QP_FIELDS, "qp"),
                              "timing": (training.TIMING_FIELDS, "timing")}[which]
            found = {}
            for name in ("monotone", "online"):
                data = files[f"{name}/run"]
                data = data.get(key, {}) if key else data
                for k, v in data.items():
                    found.setdefault(k, v)
            rows = [f"| `{k}` | {_short(v) if not isinstance(v, dict) else '(object)'} | "
                    f"{described.get(k, '')} |" for k, v in found.items()]
            header = ["| key | example | meaning |", "| --- | --- | --- |"]
        for k in found:
            if k not in described:
                logger.warning(f"{which}: the writer writes {k!r}, which has no description "
                               "in lqrl.training", location=self.get_location())
        for k in described:
            if k not in found:
                logger.warning(f"{which}: {k!r} is described but no sample run writes it",
                               location=self.get_location())
        container = nodes.container()
        self.state.nested_parse(StringList(header + rows), self.content_offset, container)
        return container.children


def setup(app: Any) -> dict[str, Any]:
    app.add_directive("lqrl-file-schema", FileSchema)
    return {"parallel_read_safe": True, "version": "1"}
