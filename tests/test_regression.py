"""Pinned behaviour: same seed, same curves.

``tests/regression/reference.npz`` was written by
``tests/regression/make_reference.py``; every refactor must leave these
results unchanged. The reference was written on one machine and is compared
here on any CPU, whose BLAS kernels sum in another order, so the comparison
allows rounding and nothing more:

- parameters within ``PARAM_RTOL`` of the largest reference parameter. The
  LSTD-Q solve amplifies float64 rounding (2.2e-16) by the condition number of
  Γ; between CPUs the online parameters were seen to differ by up to 1e-10 of
  their scale, so 1e-8 leaves a hundredfold margin. A change in behaviour
  (a different action in a step, another active set in a QP) changes the
  following data LSTD-Q accumulates and so the parameters at the scale of the
  learning itself, far above 1e-8;
- scores within ``SCORE_RTOL`` of their magnitude (a score is a sum of about
  10⁴ rewards of the same rounding, seen to differ by at most 1e-13
  relative).

Bit-identity of two runs with the same seed in one environment is tested in
``test_learning.py``.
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

#: Largest parameter difference allowed, relative to the largest reference parameter.
PARAM_RTOL = 1e-8
#: Largest score difference allowed, relative to the score's magnitude.
SCORE_RTOL = 1e-10


def _assert_close_to_rounding(actual: np.ndarray, desired: np.ndarray, rtol: float) -> None:
    np.testing.assert_allclose(actual, desired, rtol=0, atol=rtol * np.abs(desired).max())


@pytest.mark.parametrize("name", sorted(CASES))
def test_learning_run_matches_the_pinned_reference(name: str) -> None:
    problem, make, seed = CASES[name]
    result = make().learn(make_reference.DURATION, seed=seed)
    times, scores = lqrl.learning_curve(problem, result)
    ref_params = REFERENCE[f"{name}/params"]
    assert result.params.shape == ref_params.shape
    np.testing.assert_array_equal(times, REFERENCE[f"{name}/times"])
    _assert_close_to_rounding(result.params, ref_params, PARAM_RTOL)
    _assert_close_to_rounding(scores, REFERENCE[f"{name}/scores"], SCORE_RTOL)


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def _close_scores(got: object, ref: object, where: str) -> None:
    """``got`` equals ``ref`` (numbers within SCORE_RTOL, all else exactly)."""
    if isinstance(ref, dict):
        assert isinstance(got, dict) and got.keys() == ref.keys(), where
        for key in ref:
            _close_scores(got[key], ref[key], f"{where}.{key}")
    elif isinstance(ref, float):
        assert isinstance(got, float), where
        assert abs(got - ref) <= SCORE_RTOL * max(abs(ref), 1.0), (where, got, ref)
    else:
        assert got == ref, where


def test_reproduce_matches_the_pinned_reference(tmp_path: Path) -> None:
    from lqrl.reproduction import ReproduceConfig, reproduce

    out = tmp_path / "r"
    reproduce(ReproduceConfig(runs=2, duration=10.0), out, workers=1, progress=False)
    # the same rows and columns; scores within rounding (the byte-identity of two
    # runs in one environment is tested in test_reproduce.py)
    got, ref = _rows(out / "curves.csv"), _rows(HERE / "reproduce_curves.csv")
    assert len(got) == len(ref) == 12
    for g, r in zip(got, ref, strict=True):
        assert g.keys() == r.keys()
        assert (g["algorithm"], g["run"], g["time_s"]) == (r["algorithm"], r["run"], r["time_s"])
        _close_scores(float(g["score"]), float(r["score"]), f"curves.csv {r}")
    summary = json.loads((out / "summary.json").read_text())
    pinned = json.loads((HERE / "reproduce_summary.json").read_text())
    for alg in ("monotone", "online"):
        for key in ("final_score", "score_at_0s", "score_at_10s", "time_to_within_1pct_s"):
            _close_scores(summary["algorithms"][alg][key], pinned["algorithms"][alg][key],
                          f"{alg}.{key}")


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
