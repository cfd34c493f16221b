"""Reliability of ``lqrl train`` and ``lqrl reproduce``: bad files and folders are refused by
name before anything is learned or written, and a failed write never loses a finished run.

Every case here failed before (a traceback, a silent acceptance, or results replaced or lost).
The rows of ``docs/errors-reliability.md`` are checked at the end, like ``docs/errors.md``.
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import shlex
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import lqrl
import lqrl.cli.train_cmd as train_cmd
import lqrl.training
from lqrl.cli import main
from lqrl.cli.failures import RunFailedError, exit_status
from lqrl.io.checkpoint import LearnerState, load_state, save_state
from lqrl.reproduction import ReproduceConfig, reproduce
from lqrl.reproduction.runner import ClusterError
from lqrl.training import MAX_STEPS, TrainConfig

DOC = Path(__file__).resolve().parents[1] / "docs" / "errors-reliability.md"
SHORT = ["--algorithm", "online", "--duration", "3"]


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, list[str]]:
    """Exit status and stderr lines of ``lqrl argv``."""
    capsys.readouterr()
    try:
        code = main(list(argv))
    except SystemExit as exc:          # argparse
        code = int(exc.code)
    return code, capsys.readouterr().err.splitlines()


def _temporary_files(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.name.endswith((".tmp", ".partial"))
            or p.name.startswith(".lqrl-probe")]


@pytest.fixture(scope="module")
def state() -> LearnerState:
    """A checkpoint of a 3-s online run at 1.5 s, with the meta ``lqrl train`` writes."""
    saved: list[LearnerState] = []
    lqrl.OnlineLSPI(lqrl.dc_motor_problem()).learn(3.0, seed=0, checkpoint=saved.append,
                                                   checkpoint_every=1.5)
    st = saved[0]
    st.meta = {"config": TrainConfig(algorithm="online", duration=3.0).to_dict(),
               "checkpoint_every": 1.5}
    return st


def _copy(state: LearnerState, **changes: Any) -> LearnerState:
    fields = {k: getattr(state, k) for k in LearnerState.__dataclass_fields__}
    fields["meta"] = json.loads(json.dumps(state.meta))
    fields.update(changes)
    return LearnerState(**fields)


# -- exit statuses --------------------------------------------------------------------------
def test_a_failed_run_exits_1_and_bad_input_2() -> None:
    assert exit_status(lqrl.PlantError("x")) == 1
    assert exit_status(lqrl.SolverError("x")) == 1
    assert exit_status(RunFailedError("x")) == 1
    assert exit_status(ClusterError("x")) == 1
    assert exit_status(OSError(errno.ENOSPC, "full")) == 1
    assert exit_status(lqrl.InvalidParameterError("x")) == 2
    assert exit_status(lqrl.ResultsError("x")) == 2
    assert exit_status(KeyboardInterrupt()) == 130


# -- a stale checkpoint ---------------------------------------------------------------------
def test_a_finished_run_leaves_no_checkpoint(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    code, _ = _cli(capsys, "train", *SHORT, "--checkpoint-every", "1.5", "--out", str(tmp_path))
    assert code == 0
    assert (tmp_path / "run.json").is_file() and not (tmp_path / "checkpoint.npz").exists()
    assert not _temporary_files(tmp_path)


def test_resume_refuses_a_checkpoint_older_than_the_run_beside_it(
        tmp_path: Path, state: LearnerState, capsys: pytest.CaptureFixture[str]) -> None:
    code, _ = _cli(capsys, "train", *SHORT, "--seed", "3", "--out", str(tmp_path))
    assert code == 0
    before = (tmp_path / "run.json").read_bytes()
    ck = save_state(state, tmp_path / "checkpoint.npz")
    run_ns = (tmp_path / "run.json").stat().st_mtime_ns
    os.utime(ck, ns=(run_ns - 10**9, run_ns - 10**9))        # written a second before
    code, err = _cli(capsys, "train", "--resume", str(tmp_path))
    assert code == 2 and len(err) == 1
    assert "older than" in err[0] and "run.json" in err[0]
    assert (tmp_path / "run.json").read_bytes() == before


# -- the plant of a checkpoint --------------------------------------------------------------
def test_resume_refuses_another_fmu_file_at_the_same_path(
        tmp_path: Path, state: LearnerState, capsys: pytest.CaptureFixture[str]) -> None:
    fmu = tmp_path / "plant.fmu"
    fmu.write_bytes(b"first version")
    spec = f"fmu:{fmu}"
    st = _copy(state)
    st.meta["config"]["plant"] = spec
    st.meta["plant"] = {"spec": spec, "sha256": hashlib.sha256(b"first version").hexdigest()}
    save_state(st, tmp_path / "checkpoint.npz")
    fmu.write_bytes(b"second version")
    code, err = _cli(capsys, "train", "--resume", str(tmp_path))
    assert code == 2 and len(err) == 1
    assert hashlib.sha256(b"second version").hexdigest() in err[0]
    assert "another file" in err[0]


def test_plant_identity_is_the_absolute_spec_and_the_file_hash(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "m.fmu").write_bytes(b"\x00model")
    monkeypatch.chdir(tmp_path)
    ident = lqrl.training.plant_identity("fmu:m.fmu?tau_c=0.005&interface=cs")
    assert ident == {"spec": f"fmu:{tmp_path.resolve() / 'm.fmu'}?tau_c=0.005&interface=cs",
                     "sha256": hashlib.sha256(b"\x00model").hexdigest()}
    assert lqrl.training.plant_identity("linear") == {"spec": "linear", "sha256": None}


def test_reproduce_config_records_the_fmu_hash_and_a_change_is_a_difference(
        tmp_path: Path) -> None:
    fmu = tmp_path / "p.fmu"
    fmu.write_bytes(b"one")
    config = ReproduceConfig(runs=1, duration=3.0, plant=f"fmu:{fmu}")
    stored = json.loads(json.dumps(config.to_dict()))
    assert stored["plant_sha256"] == hashlib.sha256(b"one").hexdigest()
    assert config.differences(stored) == []
    fmu.write_bytes(b"two, longer")
    diff = config.differences(stored)
    assert len(diff) == 1 and diff[0].startswith("plant_sha256:")
    assert "plant_sha256" not in ReproduceConfig(runs=1, duration=3.0).to_dict()


# -- an output folder that cannot be written ------------------------------------------------
def _no_learning(*args: Any, **kwargs: Any) -> None:
    raise AssertionError("learning started although the output folder is not writable")


def test_an_unwritable_out_is_refused_before_learning(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(train_cmd, "run_experiment", _no_learning)
    (tmp_path / "afile").write_text("x")
    code, err = _cli(capsys, "train", *SHORT, "--out", str(tmp_path / "afile" / "sub"))
    assert code == 2 and len(err) == 1 and "out: expected a writable directory" in err[0]
    if Path("/proc/self").is_dir():           # a folder no one can create files in
        code, err = _cli(capsys, "train", *SHORT, "--out", "/proc")
        assert code == 2 and len(err) == 1 and "out: expected a writable directory" in err[0]


def test_a_failed_write_after_learning_saves_the_run_elsewhere(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    real = lqrl.training.atomic_write_text

    def full_disk(path: Any, text: str) -> Path:
        if Path(path).parent == out and Path(path).name == "run.json":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, text)

    monkeypatch.setattr(lqrl.training, "atomic_write_text", full_disk)
    code, err = _cli(capsys, "train", *SHORT, "--out", str(out))
    assert code == 1 and len(err[-1:]) == 1
    line = err[-1]
    assert "No space left on device" in line and "written to" in line
    rescue = Path(line.rsplit("written to ", 1)[1].split("'")[1])
    try:
        info = json.loads((rescue / "run.json").read_text())
        assert info["config"]["algorithm"] == "online" and info["n_steps"] == 600
        assert (rescue / "curve.csv").is_file() and (rescue / "policy.npz").is_file()
        # nothing of the failed attempt stays in out: no half set, no temporary file
        assert sorted(p.name for p in out.iterdir()) == []
    finally:
        for p in rescue.iterdir():
            p.unlink()
        rescue.rmdir()


# -- reproduce --out ------------------------------------------------------------------------
def test_reproduce_refuses_a_folder_of_other_files_and_an_empty_out(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "thesis.tex").write_text("mine")
    code, err = _cli(capsys, "reproduce", "--runs", "1", "--duration", "3", "--out",
                     str(tmp_path))
    assert code == 2 and len(err) == 1 and "thesis.tex" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis.tex"]
    code, err = _cli(capsys, "reproduce", "--runs", "1", "--duration", "3", "--out", "")
    assert code == 2 and len(err) == 1 and err[0].startswith("lqrl reproduce: error: out:")


# -- truncated, empty or foreign .npz files -------------------------------------------------
def _npz_variants(tmp_path: Path, good: Path) -> dict[str, Path]:
    out = {"empty": tmp_path / "empty.npz", "truncated": tmp_path / "truncated.npz",
           "foreign": tmp_path / "foreign.npz"}
    out["empty"].write_bytes(b"")
    data = good.read_bytes()
    out["truncated"].write_bytes(data[: len(data) // 2])
    buf = io.BytesIO()
    np.savez(buf, something=np.arange(3))
    out["foreign"].write_bytes(buf.getvalue())
    return out


def test_broken_checkpoints_and_policies_are_results_errors(tmp_path: Path,
                                                            state: LearnerState) -> None:
    good_ck = save_state(state, tmp_path / "good_ck.npz")
    for kind, path in _npz_variants(tmp_path, good_ck).items():
        with pytest.raises(lqrl.ResultsError, match="checkpoint") as info:
            load_state(path)
        assert str(path) in str(info.value), kind
    policy = lqrl.OnlineLSPI(lqrl.dc_motor_problem()).make_policy(
        np.zeros_like(state.params))
    good_pol = policy.save(tmp_path / "good_policy.npz")
    for kind, path in _npz_variants(tmp_path, good_pol).items():
        with pytest.raises(lqrl.ResultsError) as info:
            lqrl.load_policy(path)
        assert str(path) in str(info.value), kind


# -- checkpoint contents --------------------------------------------------------------------
def _corrupt(state: LearnerState) -> dict[str, tuple[LearnerState, str]]:
    g = state.gamma_matrix.copy()
    g[0, 0] = np.nan
    z = state.z.copy()
    z[-1] = np.nan
    pcg = state.rng_state
    return {
        "NaN gamma": (_copy(state, gamma_matrix=g), "gamma_matrix"),
        "NaN z": (_copy(state, z=z), "z in"),
        "z of another length": (_copy(state, z=state.z[:-1]), "z in"),
        "params of another shape": (_copy(state, params=state.params[:, :-1]), "snaps"),
        "gamma not square": (_copy(state, gamma_matrix=state.gamma_matrix[:-1]),
                             "gamma_matrix"),
        "MT19937 state": (_copy(state, rng_state={"bit_generator": "MT19937",
                                                   "state": {"key": [1, 2], "pos": 0}}),
                          "rng_state"),
        "malformed PCG64 state": (_copy(state, rng_state={**pcg, "state": {"state": "x"}}),
                                  "rng_state"),
        "pending rows of unequal length": (_copy(state, pending_x=state.pending_x[:-1]),
                                           "pending_x"),
        "negative step": (_copy(state, next_step=-300), "next_step"),
    }


def test_corrupt_checkpoint_fields_are_named(tmp_path: Path, state: LearnerState) -> None:
    for case, (bad, field) in _corrupt(state).items():
        path = save_state(bad, tmp_path / "checkpoint.npz")
        with pytest.raises(lqrl.ResultsError) as info:
            load_state(path)
        msg = str(info.value)
        assert field in msg and str(path) in msg, (case, msg)


def test_a_checkpoint_without_its_configuration_is_named(
        tmp_path: Path, state: LearnerState, capsys: pytest.CaptureFixture[str]) -> None:
    save_state(_copy(state, meta={"checkpoint_every": 1.5}), tmp_path / "checkpoint.npz")
    code, err = _cli(capsys, "train", "--resume", str(tmp_path))
    assert code == 2 and len(err) == 1 and "meta.config" in err[0]
    st = _copy(state)
    st.meta["config"]["duration"] = "long"
    save_state(st, tmp_path / "checkpoint.npz")
    code, err = _cli(capsys, "train", "--resume", str(tmp_path))
    assert code == 2 and len(err) == 1 and "meta.config" in err[0] and "duration" in err[0]


# -- durations and run counts ---------------------------------------------------------------
def test_huge_durations_are_refused_before_anything_is_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    dt = lqrl.dc_motor_problem().dt
    with pytest.raises(lqrl.InvalidParameterError, match="duration"):
        TrainConfig(duration=1e308)
    with pytest.raises(lqrl.InvalidParameterError, match="duration"):
        TrainConfig(duration=(MAX_STEPS + 10) * dt)
    assert TrainConfig(duration=MAX_STEPS * dt * 0.999).duration > 0
    with pytest.raises(lqrl.InvalidParameterError, match="duration"):
        ReproduceConfig(duration=1e308)
    for argv in (["train", "--duration", "1e308"], ["reproduce", "--duration", "1e308"],
                 ["reproduce", "--runs", "1000000"]):
        code, err = _cli(capsys, *argv, "--out", str(tmp_path / "o"))
        assert code == 2 and len(err) == 1, (argv, err)
        assert not (tmp_path / "o").exists(), argv


def test_timeouts_are_validated_even_without_a_scheduler(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for option in ("--scheduler-timeout", "--worker-timeout"):
        code, err = _cli(capsys, "reproduce", "--runs", "1", "--duration", "3", option, "-1",
                         "--out", str(tmp_path / "o"))
        assert code == 2 and len(err) == 1 and option[2:].replace("-", "_") in err[0]
        assert not (tmp_path / "o").exists()


# -- corrupt run records on --resume --------------------------------------------------------
@pytest.fixture(scope="module")
def small_reproduction(tmp_path_factory: pytest.TempPathFactory) -> tuple[ReproduceConfig, Path]:
    config = ReproduceConfig(runs=2, duration=3.0, variants="online")
    out = tmp_path_factory.mktemp("repro") / "r"
    with ThreadPoolExecutor(2) as ex:
        reproduce(config, out, executor=ex, progress=False)
    return config, out


def _edits() -> list[tuple[str, Any]]:
    def shorter(rec: dict[str, Any]) -> str:
        rec["scores"] = rec["scores"][:-1]
        return json.dumps(rec)

    def text_score(rec: dict[str, Any]) -> str:
        rec["scores"][0] = "high"
        return json.dumps(rec)

    def nan_score(rec: dict[str, Any]) -> str:
        rec["scores"][1] = float("nan")
        return json.dumps(rec)                 # json writes NaN, which JSON does not allow

    def run_as_text(rec: dict[str, Any]) -> str:
        rec["run"] = "1"
        return json.dumps(rec)

    def no_params(rec: dict[str, Any]) -> str:
        rec["final_params"] = []
        return json.dumps(rec)

    return [("scores", shorter), ("scores", text_score), ("NaN", nan_score),
            ("run", run_as_text), ("final_params", no_params)]


def test_corrupt_run_records_are_refused_by_file_before_anything_is_written(
        small_reproduction: tuple[ReproduceConfig, Path], tmp_path: Path) -> None:
    import shutil

    config, done = small_reproduction
    for i, (word, edit) in enumerate(_edits()):
        out = tmp_path / f"c{i}"
        shutil.copytree(done, out)
        (out / "runs" / "online-001.json").unlink()          # one run left to compute
        target = out / "runs" / "online-000.json"
        target.write_text(edit(json.loads(target.read_text())))
        before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.rglob("*")
                  if p.is_file()}
        with ThreadPoolExecutor(1) as ex, pytest.raises(lqrl.ResultsError) as info:
            reproduce(config, out, executor=ex, resume=True, progress=False)
        msg = str(info.value)
        assert str(target) in msg and word in msg, msg
        after = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.rglob("*")
                 if p.is_file()}
        assert after == before, word


# -- the documented rows --------------------------------------------------------------------
def _rows() -> list[list[str]]:
    from test_errors_doc import TABLE_HEADER, tables

    return tables(DOC.read_text(encoding="utf-8"), TABLE_HEADER)


def test_the_page_has_rows() -> None:
    assert len(_rows()) >= 8


@pytest.mark.parametrize("row", _rows(), ids=[f"{r[0]}: {r[1]}" for r in _rows()])
def test_documented_reliability_row(row: list[str], tmp_path: Path,
                                    monkeypatch: pytest.MonkeyPatch,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    from test_errors_doc import code, matches

    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "todo.txt").write_text("mine")
    expression, status, message = code(row[2]), row[3], code(row[4])
    assert expression.startswith("lqrl ") and status.startswith("exit ")
    exit_code, lines = _cli(capsys, *shlex.split(expression)[1:])
    assert exit_code == int(status.split()[1]), (exit_code, lines)
    assert len(lines) == 1, lines
    assert matches(message, lines[0]), f"\ndocumented: {message}\nactual:     {lines[0]}"



# -- temporary files of a killed write ------------------------------------------------------
def test_temporary_files_of_dead_processes_are_removed_on_resume(
        tmp_path: Path, state: LearnerState, capsys: pytest.CaptureFixture[str]) -> None:
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()                              # reaped: its pid names no process now
    stale = tmp_path / f".checkpoint.npz.{child.pid}.tmp"
    stale.write_bytes(b"half a checkpoint")
    live = tmp_path / f".curve.csv.{os.getpid()}.tmp"    # a write in progress: kept
    live.write_bytes(b"")
    assert lqrl.training.remove_stale_temporaries(tmp_path) == [stale]
    assert not stale.exists() and live.exists()
    stale.write_bytes(b"again")
    save_state(state, tmp_path / "checkpoint.npz")
    code, _ = _cli(capsys, "train", "--resume", str(tmp_path))
    assert code == 0 and not stale.exists()
