"""Settings of an online LSPI run (the paper's Sec. IV-B by default) and the
exploration schedule."""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any

from lqrl._validation import check_int, check_positive, check_sizes, fail
from lqrl.io.config_dict import ConfigDict
from lqrl.learning.qp_backends import DEFAULT_BACKEND, check_backend_name

__all__ = ["DEFAULT_QP_SOLVER", "LSPIConfig", "exploration_schedule"]

#: The QP backend of the monotone improvement unless another is asked for (a name
#: only: the solver's library is imported by the learner that uses it).
DEFAULT_QP_SOLVER = DEFAULT_BACKEND


@dataclass(frozen=True)
class LSPIConfig(ConfigDict):
    """Settings of an online LSPI run; the defaults are the paper's (Sec. IV-B).

    Attributes
    ----------
    sizes : tuple of int
        RBF grid sizes per state dimension (9×9).
    k_theta : int
        Transitions between two policy improvements (K_θ = 100).
    regularization : float
        ``Γ`` starts as this multiple of the identity (δ = 0.001); 0 is eq. (6)
        without regularization (``Γ`` may then be singular at first: its solves
        are least squares).
    epsilon0 : float
        Initial exploration probability (1).
    epsilon_final : float
        Exploration probability reached at ``epsilon_final_time`` (0.1).
    epsilon_final_time : float
        Simulated time (s) at which ``epsilon_final`` is reached (200 s).
    trial_length : float
        Length of a learning trial (1.5 s); each starts from a uniformly random state.
    snapshot_interval : float
        Simulated time (s) between two policy snapshots (5 s).
    n_samples : int
        State samples for the monotone policy improvement (N_s = 1000).
    qp_solver : str
        QP backend of the monotone improvement (:mod:`lqrl.learning.qp_backends`):
        ``"qpoases"`` (qpOASES through CasADi, the paper's; the default),
        ``"daqp"`` (the fastest measured), ``"osqp"``, ``"proxsuite"`` (these three
        with ``pip install 'lqrl[qp]'``), or ``"casadi:<plugin>"`` for another
        CasADi conic plugin.
    qp_reuse_active_set : bool
        Re-solve each monotone improvement on the previous active set first,
        keeping that solution only if it passes the QP's optimality conditions,
        and call ``qp_solver`` only when the active set changed (True; see
        :mod:`lqrl.learning.active_set`): on large fits (more than
        :data:`~lqrl.learning.monotone_fit.LARGE_FIT_SIZE` parameters) always, on
        smaller ones in front of the CasADi backends (the native libraries are
        faster alone).
    compiled : bool
        Run the steps between two events (improvements, snapshots, trial
        starts) in compiled code (:mod:`lqrl.learning.kernels`, numba) when the plant is
        a :class:`~lqrl.plants.LinearPlant`; False runs them in Python. The
        results agree to floating-point rounding.
    init : {"zero", "lqr"}
        Initial policy: the paper's (ϑ = 0, θ = 0), or seeded from the saturated
        discounted LQR policy, on the policy and the Q-function side (see
        :mod:`lqrl.learning.seeding`).
    init_weight : float
        Weight ``λ`` of the LQR Q-function prior in LSTD-Q (``init="lqr"`` only).
    policy : {"rbf", "lqr+rbf"}
        The monotone learner's policy: RBFs alone (the paper's), or the
        discounted LQR gain plus a learned monotone RBF correction
        (:class:`lqrl.policies.LQRPlusRBFPolicy`; with a zero correction it is
        the saturated LQR). Algorithm 2 only.
    region : ((float, ...), (float, ...)) or None
        ``(low, high)`` of a sub-box where monotonicity is imposed (regional
        monotonicity, e.g. a neighbourhood of the equilibrium where the
        linearisation's LQR is a good prior); None: everywhere. Algorithm 2 only.
    region_margin : float
        Grid steps by which the constrained set extends past ``region`` (3).
    hold : int
        Samples for which each chosen action (greedy or exploratory) is held
        (1, the paper's: a decision every sample). With ``hold = k`` the learner
        decides every ``k · dt`` and learns the Q-function of held actions
        (:mod:`lqrl.learning.hold`); ``k_theta`` then counts decisions, and the
        learned policy is applied every sample when it is scored or deployed.
    action_levels : int or None
        Discrete actions of the Q-function: this many equidistant levels per
        input between the problem's smallest and largest action of that input
        (:func:`lqrl.learning.decisions.with_action_levels`); None (the default):
        the problem's own actions.
    """

    sizes: tuple[int, ...] = (9, 9)
    k_theta: int = 100
    regularization: float = 1e-3
    epsilon0: float = 1.0
    epsilon_final: float = 0.1
    epsilon_final_time: float = 200.0
    trial_length: float = 1.5
    snapshot_interval: float = 5.0
    n_samples: int = 1000
    qp_solver: str = DEFAULT_QP_SOLVER
    qp_reuse_active_set: bool = True
    compiled: bool = True
    init: str = "zero"
    init_weight: float = 1.0
    policy: str = "rbf"
    region: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    region_margin: float = 3.0
    hold: int = 1
    action_levels: int | None = None

    @classmethod
    def for_problem(cls, problem: Any, **options: Any) -> LSPIConfig:
        """Settings derived from ``problem`` (trial length, exploration, grid, samples,
        policy kind); the paper's for the DC motor. See
        :func:`lqrl.learning.defaults.config_for_problem` for the rules and the
        ``options``.

        Parameters
        ----------
        problem : Problem
            The problem the run is for.
        **options
            Budgets, ``sizes``, ``algorithm`` and field overrides, as for
            :func:`~lqrl.learning.defaults.config_for_problem`.

        """
        from lqrl.learning.defaults import config_for_problem

        return config_for_problem(problem, **options)

    def __post_init__(self) -> None:
        object.__setattr__(self, "sizes", check_sizes("sizes", self.sizes))
        check_int("k_theta", self.k_theta, 1)
        check_positive("regularization", self.regularization, allow_zero=True)
        for name in ("epsilon0", "epsilon_final"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not 0.0 <= v <= 1.0:
                raise fail(name, "a probability in [0, 1]", v)
            object.__setattr__(self, name, float(v))
        if self.epsilon_final > 0 and self.epsilon0 == 0:
            raise fail("epsilon0", "a probability > 0 when epsilon_final > 0", self.epsilon0)
        if self.epsilon_final == 0 and self.epsilon0 > 0:
            raise fail("epsilon_final", "a probability > 0 (an exponential decay never reaches "
                       "0; set epsilon0 = 0 for no exploration)", self.epsilon_final)
        check_positive("epsilon_final_time", self.epsilon_final_time)
        check_positive("trial_length", self.trial_length)
        check_positive("snapshot_interval", self.snapshot_interval)
        check_int("n_samples", self.n_samples, 1)
        check_backend_name(self.qp_solver, "qp_solver")
        for name in ("qp_reuse_active_set", "compiled"):
            if not isinstance(getattr(self, name), bool):
                raise fail(name, "True or False", getattr(self, name))
        if self.init not in ("zero", "lqr"):
            raise fail("init", "'zero' or 'lqr'", self.init)
        check_positive("init_weight", self.init_weight)
        if self.policy not in ("rbf", "lqr+rbf"):
            raise fail("policy", "'rbf' or 'lqr+rbf'", self.policy)
        if self.region is not None:
            try:
                lo, hi = (tuple(float(v) for v in side) for side in self.region)
            except (TypeError, ValueError):
                raise fail("region", "(low, high), two sequences of numbers",
                           self.region) from None
            if len(lo) != len(hi) or not all(a <= b for a, b in zip(lo, hi)):
                raise fail("region", "low <= high, of equal lengths", self.region)
            object.__setattr__(self, "region", (lo, hi))
        if not (isinstance(self.region_margin, (int, float)) and self.region_margin >= 0):
            raise fail("region_margin", "a number of grid steps >= 0", self.region_margin)
        check_int("hold", self.hold, 1)
        if self.action_levels is not None:
            check_int("action_levels", self.action_levels, 2)


def exploration_schedule(config: LSPIConfig, dt: float) -> tuple[float, float]:
    """``(ε_0, ρ)`` with ``ε_k = ε_0 ρ^k``, so that ``ε`` reaches ``epsilon_final``
    at ``epsilon_final_time`` (an exponential decay per sample)."""
    if config.epsilon_final == 0 or config.epsilon0 == 0:
        return config.epsilon0, 0.0
    steps = config.epsilon_final_time / dt
    return config.epsilon0, (config.epsilon_final / config.epsilon0) ** (1.0 / steps)
