"""Refusals at the edges of the learner, the FMU builder and the problem."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import lqrl
from lqrl.io.checkpoint import LearnerState
from lqrl.plants.fmu_build import build_fmu


def _state(problem: lqrl.Problem, tmp_path: Path) -> LearnerState:
    states: list[LearnerState] = []
    lqrl.OnlineLSPI(problem).learn(6.0, seed=0, checkpoint=states.append, checkpoint_every=3.0)
    return states[0]


def test_resume_refuses_a_checkpoint_of_another_shape(problem: lqrl.Problem,
                                                      tmp_path: Path) -> None:
    state = _state(problem, tmp_path)
    bad = dataclasses.replace(state, params=np.zeros((2, 81)))
    with pytest.raises(lqrl.InvalidParameterError, match=r"parameters of shape \(3, 81\)"):
        lqrl.OnlineLSPI(problem).learn(6.0, resume=bad)
    if len(state.pending_a):
        worse = dataclasses.replace(state, pending_a=np.full_like(state.pending_a, 7))
        with pytest.raises(lqrl.InvalidParameterError, match="action indices"):
            lqrl.OnlineLSPI(problem).learn(6.0, resume=worse)
    late = dataclasses.replace(state, params_last_step=state.next_step + 5)
    with pytest.raises(lqrl.InvalidParameterError, match="params_last_step"):
        lqrl.OnlineLSPI(problem).learn(6.0, resume=late)
    # the unchanged state resumes (the refusals above were about the fields named)
    assert lqrl.OnlineLSPI(problem).learn(6.0, resume=state).n_steps == 1200


def test_fmu_build_refuses_bad_outputs_before_compiling(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    (tmp_path / "dir.fmu").mkdir()
    with pytest.raises(lqrl.InvalidParameterError, match="not an existing directory"):
        build_fmu(tmp_path / "dir.fmu")
    with pytest.raises(lqrl.InvalidParameterError, match="is a file"):
        build_fmu(tmp_path / "afile" / "x.fmu")
    with pytest.raises(lqrl.InvalidParameterError, match="is a file"):
        build_fmu(tmp_path / "afile" / "deeper" / "x.fmu")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "dir.fmu"]


def test_an_empty_score_grid_is_refused(problem: lqrl.Problem) -> None:
    with pytest.raises(lqrl.InvalidParameterError, match="at least one state"):
        dataclasses.replace(problem, eval_states=np.empty((0, 2)))
