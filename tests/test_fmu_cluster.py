"""An FMU plant on a Dask cluster: the FMU travels with the runs, checked by SHA-256.

A real ``distributed.LocalCluster`` of two worker processes, each with its own
local directory (not the FMU's folder), computes a short reproduction on the
DC motor FMU; its files must be the local pool's. The worker-side copies are
content-addressed and checked on arrival.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import pytest

from lqrl.errors import ClusterError
from lqrl.plants.fmu_build import build_fmu
from lqrl.reproduction import ReproduceConfig, comparable, reproduce
from lqrl.reproduction.shipping import CACHE_NAME, FMUPayload, fmu_payload, materialise

pytestmark = pytest.mark.skipif(shutil.which("cmake") is None,
                                reason="building the FMU needs CMake")

RUNS, DURATION = 2, 10.0


@pytest.fixture(scope="module")
def fmu_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_fmu(tmp_path_factory.mktemp("fmu") / "dc_motor.fmu")


def _config(path: Path) -> ReproduceConfig:
    return ReproduceConfig(runs=RUNS, duration=DURATION, plant=f"fmu:{path}?use_inductance=true",
                           variants=("monotone",), eval_tol=1.0)


def test_materialise_checks_the_hash_and_rewrites_only_the_path(fmu_path: Path,
                                                                tmp_path: Path) -> None:
    spec = f"fmu:{fmu_path}?use_inductance=true&J=3.5e-5"
    payload = fmu_payload(spec)
    assert payload is not None and payload.sha256 == hashlib.sha256(
        fmu_path.read_bytes()).hexdigest()
    local = materialise(spec, payload, tmp_path)
    copy = tmp_path / payload.sha256 / "dc_motor.fmu"
    assert local == f"fmu:{copy}?use_inductance=true&J=3.5e-5"
    assert copy.read_bytes() == fmu_path.read_bytes()
    copy.write_bytes(b"stale")                     # a wrong file in the cache is replaced
    assert materialise(spec, payload, tmp_path) == local
    assert copy.read_bytes() == fmu_path.read_bytes()
    bad = FMUPayload(payload.name, payload.sha256, payload.data[:-1] + b"x")
    with pytest.raises(ClusterError, match="SHA-256"):
        materialise(spec, bad, tmp_path / "other")
    assert fmu_payload("linear") is None


def test_dask_cluster_gets_the_fmu_and_the_local_results(fmu_path: Path,
                                                         tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    local = tmp_path / "local"
    reproduce(_config(fmu_path), local, workers=2, progress=False)
    scratch = tmp_path / "workers"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, local_directory=str(scratch)
                                  ) as cluster, distributed.Client(cluster) as client:
        dirs = list(client.run(lambda dask_worker: dask_worker.local_directory).values())
        remote = tmp_path / "dask"
        reproduce(_config(fmu_path), remote, scheduler=cluster.scheduler_address,
                  progress=False)
        digest = hashlib.sha256(fmu_path.read_bytes()).hexdigest()
        copies = [Path(d) / CACHE_NAME / digest / "dc_motor.fmu" for d in dirs]
        assert any(c.is_file() for c in copies), copies     # the runs used shipped copies
        assert all(c.read_bytes() == fmu_path.read_bytes() for c in copies if c.is_file())
    assert len(set(dirs)) == 2 and all(fmu_path.parent not in Path(d).parents for d in dirs)
    a = json.loads((local / "summary.json").read_text())
    b = json.loads((remote / "summary.json").read_text())
    assert comparable(a) == comparable(b)
    assert (local / "curves.csv").read_bytes() == (remote / "curves.csv").read_bytes()
    assert b["execution"]["executor"] == "dask.distributed"
