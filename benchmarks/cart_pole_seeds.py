"""Ten seeds of the monotone learner on the cart-pole with ``LSPIConfig.for_problem``'s settings.

For each variant (``zero``: the derived defaults; ``lqr``: the same with
``init="lqr"``; ``rbf_zero`` / ``rbf_lqr``: the paper's RBF policy instead of
the derived ``policy``; ``zero_trial12`` / ``lqr_trial12``: 12-s trials, what
the settling-time rule gives without the bound of 400 trials per run) it
runs ``--seeds`` seeds for ``--duration`` simulated seconds and records
each seed's score curve (every ``--every`` snapshots), the start and end
scores, and the mean end score with a 95 % Student-t confidence interval,
next to the saturated-LQR and zero-input scores. ``--bounds`` adds
what bounds the paper's RBF policy on this problem, independent of any
setting of the run: the score of the saturated LQR projected on the monotone
5⁴ RBF class by the QP of eq. (12), and policy iteration with Algorithm 2's
improvement operator on exact Q-functions (computed by simulating the model),
for the RBF and the LQR-plus-RBF policies. Results go to
``benchmarks/cart_pole_seeds.json``.

    python benchmarks/cart_pole_seeds.py                         # zero and lqr, 10 seeds, 600 s
    python benchmarks/cart_pole_seeds.py --variant rbf_zero --seeds 3 --duration 200
    python benchmarks/cart_pole_seeds.py --bounds --variant none

One core: ``OMP_NUM_THREADS=1`` is set before numpy is imported.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

import lqrl  # noqa: E402
from lqrl.evaluation.scoring import discounted_returns, horizon  # noqa: E402
from lqrl.learning.algorithms import MonotoneOnlineLSPI  # noqa: E402
from lqrl.learning.config import LSPIConfig  # noqa: E402
from lqrl.problems.problem import Problem  # noqa: E402
from lqrl.problems.registry import get_problem  # noqa: E402

OUT = Path(__file__).with_name("cart_pole_seeds.json")

#: Overrides of the derived settings per variant.
VARIANTS: dict[str, dict[str, Any]] = {
    "zero": {},
    "lqr": {"init": "lqr"},
    "rbf_zero": {"policy": "rbf"},
    "rbf_lqr": {"policy": "rbf", "init": "lqr"},
    "zero_trial12": {"trial_length": 12.0},          # the settling-time rule alone
    "lqr_trial12": {"init": "lqr", "trial_length": 12.0},
}


def mean_ci(values: list[float]) -> dict[str, float]:
    """Mean and the 95 % Student-t confidence interval of ``values``."""
    v = np.asarray(values, dtype=float)
    mean = float(v.mean())
    if len(v) < 2:
        return {"mean": mean, "ci_low": mean, "ci_high": mean}
    half = float(stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v)))
    return {"mean": mean, "ci_low": mean - half, "ci_high": mean + half}


def run_seed(problem: Problem, variant: str, duration: float, seed: int,
             every: int) -> dict[str, Any]:
    """One run: the score curve, start and end scores, wall time."""
    cfg = LSPIConfig.for_problem(problem, duration=duration, **VARIANTS[variant])
    t0 = time.perf_counter()
    res = MonotoneOnlineLSPI(problem, cfg).learn(duration, seed=seed)
    wall = time.perf_counter() - t0
    last = len(res.times) - 1
    idx = sorted(set(range(0, last + 1, every)) | {last})
    curve = [[float(res.times[i]), float(lqrl.score(problem, res.policy(i)))] for i in idx]
    return {"seed": seed, "wall_s": wall, "start": curve[0][1], "end": curve[-1][1],
            "worst": min(s for _, s in curve), "curve": curve, "qp": res.qp,
            "config": cfg.to_dict()}


def run_variant(problem: Problem, variant: str, duration: float, seeds: int, every: int,
                lqr_score: float) -> dict[str, Any]:
    """All seeds of one variant and their summary against the two goals."""
    runs = []
    for seed in range(seeds):
        runs.append(run_seed(problem, variant, duration, seed, every))
        r = runs[-1]
        print(f"{variant} seed {seed}: {r['start']:.3f} -> {r['end']:.3f} "
              f"(worst {r['worst']:.3f}) in {r['wall_s']:.0f} s", flush=True)
    ends = [r["end"] for r in runs]
    # relative shortfalls: of the end score from the saturated LQR, and from the start
    gap_lqr = [(lqr_score - e) / abs(lqr_score) for e in ends]
    drop = [(r["start"] - r["end"]) / abs(r["start"]) for r in runs]
    return {"overrides": VARIANTS[variant], "duration_s": duration, "runs": runs,
            "end": mean_ci(ends), "end_per_seed": ends,
            "start_per_seed": [r["start"] for r in runs],
            "gap_to_lqr": mean_ci(gap_lqr), "max_gap_to_lqr": max(gap_lqr),
            "drop_from_start": mean_ci(drop), "max_drop_from_start": max(drop),
            "mean_curve": np.mean([[s for _, s in r["curve"]] for r in runs], axis=0).tolist(),
            "curve_times": [t for t, _ in runs[0]["curve"]]}


def exact_policy_iteration(problem: Problem, policy: str, start: str,
                           iterations: int = 8) -> list[float]:
    """Scores of policy iteration with Algorithm 2's improvement on exact Q-functions.

    ``Q(x, a) = ρ(x, a) + γ V(sat(A x + B a))`` at the improvement samples, ``V`` the
    return of the current policy quantized to the discrete actions (the policy the
    learner evaluates), by simulation of the model; greedy discrete targets; the
    monotone QP of eq. (12). ``start``: ``"lqr"`` (the LQR policy fitted by the QP)
    or ``"zero"`` (ϑ = 0).
    """
    cfg = LSPIConfig.for_problem(problem, policy=policy)
    learner = MonotoneOnlineLSPI(problem, cfg)
    learner._init_policy(np.random.default_rng(0))
    fit, n = learner._fit, learner.grid.size
    samples = fit.samples
    steps = horizon(problem, 0.01)
    design = lqrl.discounted_lqr(problem)
    params = np.zeros((problem.ninputs, n))
    if start == "lqr":
        params = fit.fit(learner._fit_targets(design.policy(samples, problem)), params)[0]
    scores = [float(lqrl.score(problem, learner.make_policy(params)))]
    for _ in range(iterations):
        pol = learner.make_policy(params)

        def act(x: np.ndarray, pol: Any = pol) -> np.ndarray:
            return problem.actions[pol.action_index(x)]

        q = np.empty((len(samples), problem.n_actions))
        for j, a in enumerate(problem.actions):
            u = np.broadcast_to(a, (len(samples), problem.ninputs))
            x_next = problem.saturate_state(samples @ problem.A.T + u @ problem.B.T)
            q[:, j] = problem.reward(samples, u) + problem.gamma * discounted_returns(
                problem, x_next, act, steps)
        targets = problem.actions[np.argmax(q, axis=1)]
        params = fit.fit(learner._fit_targets(targets), params)[0]
        scores.append(float(lqrl.score(problem, learner.make_policy(params))))
        print(f"exact PI {policy} from {start}: {scores[-1]:.3f}", flush=True)
    return scores


def bounds(problem: Problem) -> dict[str, Any]:
    """What bounds the monotone RBF policy class on ``problem`` (see the module docstring)."""
    cfg = LSPIConfig.for_problem(problem, policy="rbf")
    learner = MonotoneOnlineLSPI(problem, cfg)
    learner._init_policy(np.random.default_rng(0))
    fit = learner._fit
    design = lqrl.discounted_lqr(problem)
    lqr_targets = design.policy(fit.samples, problem)
    projected = fit.fit(lqr_targets, np.zeros((problem.ninputs, learner.grid.size)))[0]
    free = np.linalg.lstsq(fit.phi, lqr_targets, rcond=None)[0].T
    return {
        "lqr_projected_monotone": float(lqrl.score(problem, learner.make_policy(projected))),
        "lqr_projected_unconstrained": float(lqrl.score(problem, learner.make_policy(free))),
        "exact_pi": {f"{pol}_from_{start}": exact_policy_iteration(problem, pol, start)
                     for pol in ("rbf", "lqr+rbf") for start in ("zero", "lqr")},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", action="append",
                        help=f"one of {list(VARIANTS)} or none (default: zero and lqr)")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--duration", type=float, default=600.0)
    parser.add_argument("--every", type=int, default=2, help="score every N-th snapshot")
    parser.add_argument("--bounds", action="store_true")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    problem = get_problem("cart_pole")
    design = lqrl.discounted_lqr(problem)
    lqr_score = float(lqrl.score(problem, lambda x: design.policy(x, problem)))
    data: dict[str, Any] = json.loads(args.out.read_text()) if args.out.exists() else {}
    data["reference"] = {
        "saturated_lqr": lqr_score,
        "zero_input": float(lqrl.score(problem, lambda x: np.zeros((len(x), 1)))),
        "goals": {"zero_end_within_of_lqr": 0.02, "lqr_end_drop_at_most": 0.005}}
    for variant in [v for v in (args.variant or ["zero", "lqr"]) if v != "none"]:
        data[f"{variant}@{args.duration:g}s"] = run_variant(
            problem, variant, args.duration, args.seeds, args.every, lqr_score)
        args.out.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    if args.bounds:
        data["bounds"] = bounds(problem)
    args.out.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
