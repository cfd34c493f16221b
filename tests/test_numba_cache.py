"""numba's cache folder follows lqrl's sources (a stale compiled callee is never run)."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pytest

from lqrl import _numba_cache


@pytest.fixture()
def package(tmp_path: Path) -> Path:
    """A copy of two lqrl modules, as a package whose sources a test may edit."""
    root = Path(_numba_cache.__file__).parent
    copy = tmp_path / "pkg"
    (copy / "plants").mkdir(parents=True)
    shutil.copy(root / "_numba_cache.py", copy / "a.py")
    shutil.copy(root / "plants" / "fmu_abi.py", copy / "plants" / "b.py")
    return copy


def test_any_edit_of_any_module_moves_the_cache(package: Path) -> None:
    first = _numba_cache.cache_dir(package)
    assert _numba_cache.cache_dir(package) == first            # same sources, same folder
    callee = package / "plants" / "b.py"
    callee.write_text(callee.read_text() + "\n# edited\n")
    second = _numba_cache.cache_dir(package)
    assert second != first and second.parent == first.parent
    (package / "plants" / "c.py").write_text("x = 1\n")        # a new module too
    assert _numba_cache.cache_dir(package) not in (first, second)


def test_configure_keeps_a_chosen_folder_and_prunes_only_stale_ones(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    _numba_cache.configure()
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "mine")
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    monkeypatch.setattr(_numba_cache, "cache_dir", lambda: tmp_path / "numba" / "now")
    old, recent = tmp_path / "numba" / "old", tmp_path / "numba" / "recent"
    for folder in (old, recent):
        folder.mkdir(parents=True)
    week_ago = time.time() - _numba_cache.STALE_AFTER_S - 60
    os.utime(old, (week_ago, week_ago))
    _numba_cache.configure()
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "numba" / "now")
    assert (tmp_path / "numba" / "now").is_dir() and recent.is_dir() and not old.exists()


def _numba_modules() -> list[str]:
    root = Path(_numba_cache.__file__).parent
    return sorted(".".join(("lqrl", *p.relative_to(root).with_suffix("").parts))
                  for p in root.rglob("*.py")
                  if "\nimport numba" in p.read_text() or "\nfrom numba" in p.read_text())


def test_every_module_with_compiled_code_points_the_cache_first(tmp_path: Path) -> None:
    """Whichever of them is imported first, numba caches into lqrl's folder, never
    beside the installed sources."""
    import subprocess
    import sys

    modules = _numba_modules()
    assert "lqrl.plants.fmu_cvode" in modules and "lqrl.learning.kernels" in modules
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    for module in modules:
        out = subprocess.run(
            [sys.executable, "-c", f"import {module}, numba; print(numba.config.CACHE_DIR)"],
            capture_output=True, text=True, env=env, check=True, cwd=tmp_path).stdout
        assert out.strip() == str(_numba_cache.cache_dir()), module
