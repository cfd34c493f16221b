"""A light top-level import: ``import lqrl`` and the CLI's parser load no heavy
dependency, and every public name still resolves (at first use)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import lqrl

HEAVY = ("control", "casadi", "matplotlib", "numba", "scipy.signal", "fmpy")


def _loaded_after(code: str) -> list[str]:
    probe = (f"import sys\n{code}\nimport json\n"
             f"print(json.dumps([m for m in {list(HEAVY)!r} if m in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_lqrl_imports_no_heavy_dependency() -> None:
    assert _loaded_after("import lqrl") == []


def test_building_the_cli_parser_imports_no_heavy_dependency() -> None:
    assert _loaded_after("from lqrl.cli import build_parser\nbuild_parser()") == []


def test_every_public_name_resolves() -> None:
    for name in lqrl.__all__:
        assert getattr(lqrl, name) is not None, name
    assert set(lqrl.__all__) <= set(dir(lqrl))
    assert lqrl.Problem is lqrl.problems.problem.Problem
    assert lqrl.discounted_lqr is lqrl.control.lqr.discounted_lqr


def test_moved_names_warn_and_unknown_names_fail() -> None:
    with pytest.warns(DeprecationWarning, match="lqrl.learning.lstdq.LSTDQ"):
        assert lqrl.LSTDQ is lqrl.learning.lstdq.LSTDQ
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        lqrl.nonsense  # noqa: B018
