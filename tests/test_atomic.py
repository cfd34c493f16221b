"""Atomic writes: unique temporary files per call, the old file kept on failure, in every
writer (train files, C, CasADi, cosim trajectories)."""

from __future__ import annotations

import os
import stat
import threading
from pathlib import Path

import numpy as np
import pytest

import lqrl
from lqrl.export import export_policy
from lqrl.export.cosim import write_trajectory
from lqrl.io import atomic
from lqrl.io.atomic import atomic_write_bytes, temporary_pid
from lqrl.learning.basis import RBFGrid


def _policy() -> lqrl.MonotoneRBFPolicy:
    grid = RBFGrid([-np.pi, -16 * np.pi], [np.pi, 16 * np.pi], (3, 3))
    return lqrl.MonotoneRBFPolicy(grid, np.linspace(-5, 5, 9)[None, :], [-10.0], [10.0])


def test_threads_writing_one_target_never_share_a_temporary(tmp_path: Path) -> None:
    target = tmp_path / "shared.bin"
    payloads = [bytes([i]) * 200_000 for i in range(8)]
    errors: list[BaseException] = []

    def write(data: bytes) -> None:
        try:
            for _ in range(5):
                atomic_write_bytes(target, data)
        except BaseException as exc:       # reported below
            errors.append(exc)

    threads = [threading.Thread(target=write, args=(p,)) for p in payloads]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert target.read_bytes() in payloads          # one whole payload, never a mix
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shared.bin"]


def test_new_files_get_the_usual_permissions(tmp_path: Path) -> None:
    mask = os.umask(0o022)
    os.umask(mask)
    path = atomic_write_bytes(tmp_path / "f.txt", b"x")
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
    path.chmod(0o640)
    atomic_write_bytes(path, b"y")
    assert stat.S_IMODE(path.stat().st_mode) == 0o640


def test_temporary_names_carry_the_writer_pid(tmp_path: Path) -> None:
    tmp = atomic.temporary_name(tmp_path / "curve.csv")
    assert tmp.parent == tmp_path and tmp.name.startswith(".curve.csv.")
    assert temporary_pid(tmp) == os.getpid()
    assert temporary_pid(tmp_path / ".curve.csv.123.tmp") == 123       # the older form
    assert temporary_pid(tmp_path / "curve.csv") is None


def _failing_replace(monkeypatch: pytest.MonkeyPatch) -> None:
    def replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "replace", replace)


@pytest.mark.parametrize("fmt,name", [("c", "c"), ("casadi", "p.casadi")])
def test_export_writers_keep_the_old_files_when_a_write_fails(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fmt: str, name: str) -> None:
    policy = _policy()
    written = export_policy(policy, fmt, tmp_path / name, problem="dc_motor")
    before = {p: p.read_bytes() for p in written}
    other = policy.with_parameters(np.zeros((1, 9)))
    _failing_replace(monkeypatch)
    with pytest.raises(OSError, match="No space"):
        export_policy(other, fmt, tmp_path / name, problem="dc_motor")
    assert {p: p.read_bytes() for p in written} == before
    assert not [p for p in tmp_path.rglob(".*") if p.name.endswith(".tmp")]


def test_trajectory_csv_is_written_atomically(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    tr = {"t": np.array([0.0, 0.1]), "x": np.zeros((2, 2)), "u": np.zeros((1, 1)),
          "r": np.zeros(1), "state_names": ("a", "b"), "input_names": ("u",)}
    path = write_trajectory(tr, tmp_path / "trajectory.csv")
    before = path.read_bytes()
    _failing_replace(monkeypatch)
    with pytest.raises(OSError):
        write_trajectory({**tr, "x": np.ones((2, 2))}, path)
    assert path.read_bytes() == before
