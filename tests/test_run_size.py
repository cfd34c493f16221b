"""The memory a run may use: the host's, or a container's cgroup limit (v1 and v2)."""

from __future__ import annotations

from pathlib import Path

import pytest

from lqrl.errors import InvalidParameterError
from lqrl.learning import run_size
from lqrl.learning.run_size import cgroup_memory_available, check_fits, estimate_run_size

GIB = 2**30


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def test_cgroup_v2_limit_minus_usage(tmp_path: Path) -> None:
    root = tmp_path / "cgroup"
    _write(root / "cgroup.controllers", "cpu memory\n")
    _write(root / "box" / "memory.max", f"{2 * GIB}\n")
    _write(root / "box" / "memory.current", f"{GIB // 2}\n")
    _write(root / "box" / "run" / "memory.max", "max\n")          # no limit of its own
    _write(root / "box" / "run" / "memory.current", "1000\n")
    proc = tmp_path / "proc-cgroup"
    _write(proc, "0::/box/run\n")
    assert cgroup_memory_available(root, proc) == 2 * GIB - GIB // 2


def test_cgroup_v1_limit_and_the_unlimited_value(tmp_path: Path) -> None:
    root = tmp_path / "cgroup"
    _write(root / "memory" / "docker" / "abc" / "memory.limit_in_bytes", f"{GIB}\n")
    _write(root / "memory" / "docker" / "abc" / "memory.usage_in_bytes", f"{GIB // 4}\n")
    _write(root / "memory" / "memory.limit_in_bytes", "9223372036854771712\n")
    _write(root / "memory" / "memory.usage_in_bytes", f"{8 * GIB}\n")
    proc = tmp_path / "proc-cgroup"
    _write(proc, "5:cpu,cpuacct:/docker/abc\n4:memory:/docker/abc\n0::/\n")
    assert cgroup_memory_available(root, proc) == GIB - GIB // 4
    _write(proc, "4:memory:/\n")                  # the host's group: unlimited
    assert cgroup_memory_available(root, proc) is None


def test_cgroup_v1_container_sees_its_own_group_as_the_root(tmp_path: Path) -> None:
    root = tmp_path / "cgroup"
    _write(root / "memory" / "memory.limit_in_bytes", f"{3 * GIB}\n")
    _write(root / "memory" / "memory.usage_in_bytes", f"{GIB}\n")
    proc = tmp_path / "proc-cgroup"
    _write(proc, "4:memory:/kubepods/pod1/c2\n")      # a host path not mounted here
    assert cgroup_memory_available(root, proc) == 2 * GIB


def test_no_cgroup_information(tmp_path: Path) -> None:
    assert cgroup_memory_available(tmp_path, tmp_path / "missing") is None


def test_a_run_beyond_the_container_limit_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(run_size, "_meminfo_available", lambda: 64 * GIB)
    monkeypatch.setattr(run_size, "cgroup_memory_available", lambda: GIB)
    assert run_size.available_memory() == GIB
    size = estimate_run_size((9, 9, 9, 9), 3, 1, 13122, 122, True)   # about 3.2 GiB
    assert size.bytes > GIB
    with pytest.raises(InvalidParameterError, match=r"1\.00 GiB available"):
        check_fits(size, (9, 9, 9, 9))
