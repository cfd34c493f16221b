"""Shared fixtures of the lqrl test suite.

Learning runs are the expensive part of the suite, so the short runs used by
several test modules are made once per session. Every run has a fixed seed.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

import lqrl
from lqrl.control.lqr import LQRDesign
from lqrl.learning.loop import LearningResult

settings.register_profile(
    "lqrl",
    deadline=None,
    max_examples=40,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
    database=None,
)
settings.load_profile("lqrl")


@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config: pytest.Config) -> None:
    """Run the whole suite on every core when pytest-xdist is installed.

    Only a run of the whole suite (no test paths given, no ``-n`` option) is
    spread over the cores; a run of chosen tests stays in one process, and
    without pytest-xdist the suite runs in one process as before. ``-n 0``
    forces one process.
    """
    whole_suite = config.args_source == pytest.Config.ArgsSource.TESTPATHS
    if not whole_suite or not config.pluginmanager.hasplugin("xdist"):
        return
    if config.option.numprocesses is None and not hasattr(config, "workerinput"):
        cores = (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                 else os.cpu_count() or 1)
        config.option.numprocesses = min(4, cores)

#: Simulated length (s) of the short learning runs shared by the tests.
SHORT_RUN_S = 30.0


@pytest.fixture(scope="session")
def problem() -> lqrl.Problem:
    """The paper's DC motor problem (γ = 0.95)."""
    return lqrl.dc_motor_problem()


@pytest.fixture(scope="session")
def design(problem: lqrl.Problem) -> LQRDesign:
    """Discounted LQR design of the DC motor at the problem's γ."""
    return lqrl.discounted_lqr(problem)


@pytest.fixture(scope="session")
def zero_score(problem: lqrl.Problem) -> float:
    """Score of the policy u ≡ 0 on the paper's X0."""
    return lqrl.score(problem, lambda x: np.zeros((x.shape[0], problem.ninputs)))


@pytest.fixture(scope="session")
def lqr_score(problem: lqrl.Problem, design: LQRDesign) -> float:
    """Score of the saturated discounted-LQR policy on the paper's X0."""
    return lqrl.score(problem, lambda x: design.policy(x, problem))


@pytest.fixture(scope="session")
def online_run(problem: lqrl.Problem) -> LearningResult:
    """Algorithm 1, paper settings, SHORT_RUN_S simulated seconds, seed 0."""
    return lqrl.OnlineLSPI(problem).learn(SHORT_RUN_S, seed=0)


@pytest.fixture(scope="session")
def monotone_run(problem: lqrl.Problem) -> LearningResult:
    """Algorithm 2, paper settings, SHORT_RUN_S simulated seconds, seed 0."""
    return lqrl.MonotoneOnlineLSPI(problem).learn(SHORT_RUN_S, seed=0)
