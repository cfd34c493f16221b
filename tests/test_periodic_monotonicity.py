"""Monotonicity along a periodic state: refused round the whole circle, derived as a
regional prior about the equilibrium by ``LSPIConfig.for_problem``."""

from __future__ import annotations

import math

import numpy as np
import pytest

import lqrl
from lqrl.errors import InvalidParameterError
from lqrl.learning.algorithms import MonotoneOnlineLSPI
from lqrl.learning.basis import RBFGrid
from lqrl.learning.defaults import default_region
from lqrl.learning.monotone_fit import MonotonePolicyFit
from lqrl.policies import check_periodic_monotonicity, monotonicity_constraints, region_mask

LOW, HIGH = [-math.pi, -10.0], [math.pi, 10.0]


def _grid(n: int = 11) -> RBFGrid:
    return RBFGrid(LOW, HIGH, (n, 7), periodic=(True, False))


def _samples(n: int = 2000) -> np.ndarray:
    return np.random.default_rng(0).uniform(LOW, HIGH, (n, 2))


@pytest.fixture(scope="module")
def pendulum() -> lqrl.Problem:
    return lqrl.get_problem("pendulum_swingup")


def test_the_ordered_parameters_round_a_circle_give_a_rising_policy() -> None:
    # why the refusal: parameters that satisfy every constraint row along the periodic
    # axis (decreasing in the angle) make a policy that rises again next to the wrap
    grid = _grid()
    params = -np.repeat(np.arange(11.0), 7)[None, :]           # ϑ decreasing in the angle
    C = monotonicity_constraints(grid.sizes, [[-1, 0]])
    assert np.all(C @ params.ravel() <= 0)
    policy = lqrl.MonotoneRBFPolicy(grid, params, [-1e9], [1e9])
    a = np.linspace(2.0, math.pi, 201)          # from the last centres to the wrap
    u = policy.raw(np.c_[a, np.zeros_like(a)])[:, 0]
    assert u[-1] - u.min() > 3.0


def test_monotonicity_round_the_whole_circle_is_refused() -> None:
    with pytest.raises(InvalidParameterError, match=r"delta.*periodic state 0.*region"):
        MonotonePolicyFit(_grid(), [[-1, -1]], _samples())
    with pytest.raises(InvalidParameterError, match="whole box"):
        check_periodic_monotonicity(_grid(), [[-1, 0]])


def test_the_learner_names_the_angle_and_the_remedy(pendulum: lqrl.Problem) -> None:
    cfg = lqrl.LSPIConfig(sizes=(11, 11), policy="lqr+rbf")
    with pytest.raises(InvalidParameterError) as err:
        MonotoneOnlineLSPI(pendulum, cfg)
    text = str(err.value)
    assert text.startswith("delta_mon:") and "'angle'" in text
    assert "region" in text and "delta_mon[:, 0] = 0" in text


def test_a_region_whose_margin_wraps_round_is_refused() -> None:
    grid = _grid()
    # [-π, -2] alone leaves out the centres below π, but a margin of 2 steps reaches
    # past -π and wraps round onto them
    narrow = region_mask(grid, [-math.pi, -10.0], [-2.0, 10.0], margin=0.0)
    wide = region_mask(grid, [-math.pi, -10.0], [-2.0, 10.0], margin=2.0)
    assert narrow[0].all() and not narrow[-1].any()
    assert wide[-1].all() and wide[-2].all() and not wide[-3].any()
    MonotonePolicyFit(grid, [[-1, -1]], _samples(), inside=narrow)      # accepted
    with pytest.raises(InvalidParameterError, match="spans the wrap"):
        MonotonePolicyFit(grid, [[-1, -1]], _samples(), inside=wide)


def test_no_direction_along_the_periodic_state_is_accepted() -> None:
    fit = MonotonePolicyFit(_grid(), [[0, -1]], _samples())
    assert fit.constraints.shape[0] == 11 * 6


def test_the_periodic_margin_is_measured_in_the_periodic_grid_step() -> None:
    grid = _grid(12)                          # centres every π/6, one on 0
    mask = region_mask(grid, [-0.1, -10.0], [0.1, 10.0], margin=1.0)
    along = mask.any(axis=1)
    assert np.flatnonzero(along).tolist() == [5, 6, 7]   # -π/6, 0, π/6


def test_for_problem_derives_a_region_about_the_upright(pendulum: lqrl.Problem) -> None:
    cfg = lqrl.LSPIConfig.for_problem(pendulum, duration=300.0)
    assert cfg.region is not None
    (lo, hi), margin = cfg.region, cfg.region_margin
    assert margin == 1.0
    # angle: a quarter of the circle centred on the upright (±π/4), speed: free
    assert lo[0] == pytest.approx(-math.pi / 4) and hi[0] == pytest.approx(math.pi / 4)
    assert (lo[1], hi[1]) == (pendulum.state_low[1], pendulum.state_high[1])
    learner = MonotoneOnlineLSPI(pendulum, cfg)          # accepted: excludes the wrap
    along = learner.inside.any(axis=1)
    centres = learner.grid.centers_1d[0]
    assert not along[0] and not along[-1]
    assert np.all(np.abs(centres[along]) < math.pi / 2)
    assert along[np.argmin(np.abs(centres))]             # the centre nearest the upright
    # online LSPI has no region; a problem without periodic states gets none
    assert lqrl.LSPIConfig.for_problem(pendulum, algorithm="online").region is None
    assert lqrl.LSPIConfig.for_problem(lqrl.get_problem("cart_pole")).region is None


def test_a_coarse_grid_drops_the_margin_that_would_reach_the_wrap() -> None:
    problem = lqrl.get_problem("pendulum_swingup")
    # two centres (-π and 0), a step of π: ±π/4 widened by it would take in -π
    region, margin = default_region(problem, (2, 3))
    assert margin == 0.0 and region[1][0] == pytest.approx(math.pi / 4)
    assert default_region(problem, (11, 11))[1] == 1.0
    assert default_region(problem, (11, 11), delta_mon=[[0, -1]]) is None


def test_the_derived_regional_fit_is_monotone_inside_and_free_outside(
        pendulum: lqrl.Problem) -> None:
    cfg = lqrl.LSPIConfig.for_problem(pendulum, duration=300.0)
    grid = RBFGrid(pendulum.state_low, pendulum.state_high, cfg.sizes, periodic=(True, False))
    samples = np.random.default_rng(1).uniform(pendulum.state_low, pendulum.state_high,
                                               (3000, 2))
    # targets rising in the angle near the upright (the opposite of the imposed
    # decreasing order) and again next to the wrap
    targets = np.clip(3 * np.sin(2 * samples[:, :1]), -3, 3)
    inside = region_mask(grid, *cfg.region, margin=cfg.region_margin)
    fit = MonotonePolicyFit(grid, [[-1, -1]], samples, inside=inside)
    params, ok = fit.fit(targets, np.zeros((1, grid.size)))
    assert ok
    assert np.all(fit.constraints @ params.ravel() <= 1e-9)
    along = inside.any(axis=1)
    theta = params.reshape(grid.sizes)[along]            # the constrained angles
    assert np.all(np.diff(theta, axis=0) <= 1e-9)        # ordered along the angle there
    policy = lqrl.MonotoneRBFPolicy(grid, params, [-1e9], [1e9])
    a = np.linspace(2.4, 3.0, 31)                        # next to the wrap: free, rising
    u = policy.raw(np.c_[a, np.zeros_like(a)])[:, 0]
    assert u[-1] - u[0] > 1.0
