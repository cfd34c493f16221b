"""Pinned behaviour: same seed, same curves.

``tests/regression/reference.npz`` was written by
``tests/regression/make_reference.py`` from the code before the package was
reorganised; every refactor must leave these results unchanged. Algorithm 1
(greedy policies) is compared bit for bit; Algorithm 2 within 1e-10 (its QP
solutions carry rounding from the solver's summation order).
"""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

import lqrl

HERE = Path(__file__).resolve().parent / "regression"
_spec = importlib.util.spec_from_file_location("make_reference", HERE / "make_reference.py")
make_reference = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_reference)
REFERENCE = dict(np.load(HERE / "reference.npz"))
CASES = make_reference.cases()


@pytest.mark.parametrize("name", sorted(CASES))
def test_learning_run_matches_the_pinned_reference(name: str) -> None:
    problem, make, seed = CASES[name]
    result = make().learn(make_reference.DURATION, seed=seed)
    times, scores = lqrl.learning_curve(problem, result)
    ref_params = REFERENCE[f"{name}/params"]
    assert result.params.shape == ref_params.shape
    np.testing.assert_array_equal(times, REFERENCE[f"{name}/times"])
    if "online" in name:
        np.testing.assert_array_equal(result.params, ref_params)
        np.testing.assert_array_equal(scores, REFERENCE[f"{name}/scores"])
    else:
        np.testing.assert_allclose(result.params, ref_params, rtol=0, atol=1e-10)
        np.testing.assert_allclose(scores, REFERENCE[f"{name}/scores"], rtol=0, atol=1e-9)


def test_reproduce_matches_the_pinned_reference(tmp_path: Path) -> None:
    from lqrl.reproduction import ReproduceConfig, reproduce

    out = tmp_path / "r"
    reproduce(ReproduceConfig(runs=2, duration=10.0), out, workers=1, progress=False)
    assert (out / "curves.csv").read_bytes() == (HERE / "reproduce_curves.csv").read_bytes()
    got = json.loads((out / "summary.json").read_text())
    ref = json.loads((HERE / "reproduce_summary.json").read_text())
    for alg in ("monotone", "online"):
        for key in ("final_score", "score_at_0s", "score_at_10s", "time_to_within_1pct_s"):
            assert got["algorithms"][alg][key] == ref["algorithms"][alg][key], (alg, key)
    with open(out / "curves.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 12


def test_moved_names_and_modules_still_resolve_with_a_deprecation_warning() -> None:
    import importlib
    import sys

    from lqrl.learning.basis import RBFGrid

    with pytest.warns(DeprecationWarning, match="lqrl.learning.basis.RBFGrid"):
        assert lqrl.RBFGrid is RBFGrid
    sys.modules.pop("lqrl.basis", None)
    with pytest.warns(DeprecationWarning, match="import lqrl.learning.basis instead"):
        old = importlib.import_module("lqrl.basis")
    assert old.RBFGrid is RBFGrid
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        lqrl.nonsense  # noqa: B018
