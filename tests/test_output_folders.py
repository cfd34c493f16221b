"""Output folders: lqrl never writes into a folder of someone else's files, nor into the
current folder by an empty --out, and a C export into 'policy.c' is refused clearly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import lqrl
from lqrl.cli import main
from lqrl.io.folders import check_output_folder
from lqrl.learning.basis import RBFGrid


@pytest.fixture()
def policy_file(tmp_path: Path) -> Path:
    grid = RBFGrid([-np.pi, -16 * np.pi], [np.pi, 16 * np.pi], (3, 3))
    policy = lqrl.MonotoneRBFPolicy(grid, np.zeros((1, 9)), [-10.0], [10.0])
    return lqrl.save_policy(policy, tmp_path / "policy.npz")


def test_reproduce_refuses_a_folder_of_the_users_files(tmp_path: Path, capsys) -> None:
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "report.md").write_text("my own notes\n")
    code = main(["reproduce", "--runs", "1", "--duration", "5", "--out", str(notes)])
    assert code == 2
    assert "notes" in capsys.readouterr().err
    assert (notes / "report.md").read_text() == "my own notes\n"
    assert sorted(p.name for p in notes.iterdir()) == ["report.md"]


def test_train_refuses_a_folder_of_the_users_files(tmp_path: Path, capsys) -> None:
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "curve.csv").write_text("mine\n")
    assert main(["train", "--duration", "3", "--out", str(notes)]) == 2
    assert "expected a new or empty folder" in capsys.readouterr().err
    assert (notes / "curve.csv").read_text() == "mine\n"


@pytest.mark.parametrize("command", [["train", "--duration", "3"],
                                     ["reproduce", "--runs", "1", "--duration", "5"]])
def test_an_empty_out_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys,
                                 command: list[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert main([*command, "--out", ""]) == 2
    assert "out: expected" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_c_export_into_a_file_name_is_refused(tmp_path: Path, policy_file: Path,
                                              capsys) -> None:
    target = tmp_path / "policy.c"
    assert main(["export", str(policy_file), "--format", "c", "--out", str(target)]) == 2
    err = capsys.readouterr().err
    assert "lqrl_policy.c and lqrl_policy.h" in err and "policy'" in err
    assert not target.exists()


def test_own_folders_are_accepted(tmp_path: Path) -> None:
    assert check_output_folder(tmp_path / "new", ("run.json",)) == tmp_path / "new"
    run = tmp_path / "run"
    run.mkdir()
    (run / ".hidden").write_text("")
    check_output_folder(run, ("run.json",))                 # hidden files only: empty
    (run / "curve.csv").write_text("")
    with pytest.raises(lqrl.InvalidParameterError, match=r"curve\.csv"):
        check_output_folder(run, ("run.json",))
    (run / "run.json").write_text("{}")
    assert check_output_folder(run, ("run.json",)) == run
    with pytest.raises(lqrl.InvalidParameterError, match="a file"):
        check_output_folder(run / "run.json", ("run.json",))
