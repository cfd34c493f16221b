"""Gymnasium environments of lqrl's problems, for deep-RL baselines.

:class:`ProblemEnv` wraps a :class:`~lqrl.problems.problem.Problem` and a
plant with lqrl's own conventions, so a deep-RL agent sees exactly the task
lqrl's learners see:

* observations: the state, a ``Box`` over the state box (float64);
* actions: a ``Box`` over the input box (applied after saturation to it, as
  lqrl's policies do), or with ``discrete=True`` a ``Discrete`` over
  ``problem.actions``;
* reward: ``problem.reward(x, u)`` of the current state and the applied input;
* episodes: one trial; ``reset`` draws ``x0`` uniformly in the state box from
  the environment's ``np_random`` (or takes ``options={"x0": ...}``), and the
  episode is truncated (never terminated) after ``trial_length`` seconds.

Importing this module registers ``lqrl/DCMotor-v0``, ``lqrl/TwoInertia-v0`` and
one id per further registry problem (CamelCase of its name), so
``gymnasium.make("lqrl/DCMotor-v0")`` works after ``import lqrl.envs`` (or
directly as ``gymnasium.make("lqrl.envs:lqrl/DCMotor-v0")``). Gymnasium is an
optional dependency: ``pip install "lqrl[gym]"``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from lqrl.errors import DependencyError

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as exc:
    raise DependencyError(f"lqrl.envs needs gymnasium ({exc}); install it with "
                          "'pip install \"lqrl[gym]\"'") from exc

from lqrl._validation import check_positive, fail
from lqrl.problems.problem import Problem

__all__ = ["ENV_IDS", "ProblemEnv", "env_id", "register_envs"]

_CAMEL = {"dc_motor": "DCMotor", "two_inertia": "TwoInertia"}


def env_id(problem_name: str) -> str:
    """The Gymnasium id of a registry problem, e.g. ``"lqrl/DCMotor-v0"``."""
    camel = _CAMEL.get(problem_name) or "".join(p.capitalize() for p in problem_name.split("_"))
    return f"lqrl/{camel}-v0"


class ProblemEnv(gymnasium.Env):  # type: ignore[misc]
    """A Gymnasium environment of an lqrl problem.

    Parameters
    ----------
    problem : Problem or str
        The problem, or a registry name (default ``"dc_motor"``).
    plant : Plant or str, optional
        The system stepped: a :class:`~lqrl.plants.Plant` or a plant spec
        (``"problem"``, ``"linear"``, ``"fmu:PATH[?...]"``, see :mod:`lqrl.plants.spec`);
        default the problem's own plant (its linear model, or e.g. the nonlinear
        pendulum of ``pendulum_swingup``).
        A plant built here from a spec is closed by :meth:`close`.
    discrete : bool
        ``Discrete`` actions indexing ``problem.actions`` instead of a ``Box``.
    trial_length : float
        Episode length (s) before truncation; lqrl's default trial is 1.5 s.
    render_mode : None
        No rendering is offered.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, problem: Problem | str = "dc_motor", plant: Any = None,
                 discrete: bool = False, trial_length: float = 1.5,
                 render_mode: str | None = None) -> None:
        from lqrl.plants.spec import make_plant
        from lqrl.problems.registry import get_problem

        if render_mode is not None:
            raise fail("render_mode", "None (no rendering)", render_mode)
        self.problem = get_problem(problem) if isinstance(problem, str) else problem
        if not isinstance(self.problem, Problem):
            raise fail("problem", "an lqrl Problem or a registry name", problem)
        prob = self.problem
        self._own_plant = plant is None or isinstance(plant, str)
        self.plant = make_plant(plant or "problem", prob) if self._own_plant else plant
        self.discrete = bool(discrete)
        self.trial_steps = int(round(check_positive("trial_length", trial_length) / prob.dt))
        if self.trial_steps < 1:
            raise fail("trial_length", f"at least one sampling period ({prob.dt} s)",
                       trial_length)
        self.observation_space = spaces.Box(prob.state_low.copy(), prob.state_high.copy(),
                                            dtype=np.float64)
        self.action_space = (spaces.Discrete(prob.n_actions) if self.discrete else
                             spaces.Box(prob.input_low.copy(), prob.input_high.copy(),
                                        dtype=np.float64))
        self.render_mode = None
        self._x: np.ndarray | None = None
        self._k = 0

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start a trial at ``options["x0"]`` or at a uniform draw in the state box."""
        super().reset(seed=seed)
        prob = self.problem
        if options and "x0" in options:
            x0 = prob.check_states("options['x0']", np.reshape(options["x0"], (1, -1)))[0]
        else:
            x0 = self.np_random.uniform(prob.state_low, prob.state_high)
        self._x = np.asarray(self.plant.reset(x0), dtype=np.float64)
        self._k = 0
        return self._x.copy(), {}

    def input_of(self, action: Any) -> np.ndarray:
        """The plant input applied for ``action`` (saturated, or the indexed action)."""
        prob = self.problem
        if self.discrete:
            a = int(action)
            if not 0 <= a < prob.n_actions:
                raise fail("action", f"an action index in [0, {prob.n_actions})", action)
            return prob.actions[a].copy()
        u = np.asarray(action, dtype=np.float64).reshape(-1)
        if u.shape != (prob.ninputs,) or not np.all(np.isfinite(u)):
            raise fail("action", f"{prob.ninputs} finite input(s)", action)
        return prob.saturate_input(u)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` for one sampling period."""
        if self._x is None:
            raise fail("step", "a call to reset() first", "step() before reset()")
        u = self.input_of(action)
        reward = float(self.problem.reward(self._x, u))
        self._x = np.asarray(self.plant.step(u), dtype=np.float64)
        self._k += 1
        return self._x.copy(), reward, False, self._k >= self.trial_steps, {"u": u}

    def close(self) -> None:
        """Close the plant if this environment built it."""
        if self._own_plant and getattr(self, "plant", None) is not None:
            self.plant.close()


def register_envs() -> tuple[str, ...]:
    """Register one id per registry problem (idempotent); returns the ids."""
    from lqrl.problems.registry import problem_names

    ids = []
    for name in problem_names():
        eid = env_id(name)
        if eid not in gymnasium.registry:
            gymnasium.register(id=eid, entry_point="lqrl.envs:ProblemEnv",
                               kwargs={"problem": name}, disable_env_checker=False)
        ids.append(eid)
    return tuple(ids)


#: The registered environment ids.
ENV_IDS: tuple[str, ...] = register_envs()
