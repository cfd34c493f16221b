"""The DC motor's plain learner over many seeds: chance, or an implementation detail?

Usage::

    python benchmarks/online_seeds.py [--quick] [--seeds N] [--workers W]
        [--out FILE.json] [--figures DIR] [--from-json FILE.json]

Runs ``lqrl.OnlineLSPI(lqrl.dc_motor_problem()).learn(600, seed=s)`` for
``s = 0 .. N-1`` (the paper's settings, Algorithm 1) in three variants, the
same seeds for each:

``default``
    lqrl as it is: ε decays exponentially per sample (ε0 = 1, 0.1 at 200 s),
    the policy is improved until the end of the run.
``step_epsilon``
    The authors' toolbox's schedule: ``ε_k = ε0 ρ^⌊k dt⌋``, one step per
    simulated second, ``ρ`` such that ε reaches 0.1 at 200 s, no floor.
``early_stop``
    The toolbox's stopping rule: once an improvement changes θ by at most
    0.01 (2-norm), the policy is kept fixed for the rest of the run.
``default_spawned``
    lqrl as it is, seed ``s`` replaced by the stream ``lqrl reproduce --seed 0``
    gives its online run ``s``: ``SeedSequence(0).spawn(2)[1].spawn(N)[s]``
    (so its first 20 runs are the reproduction's; unpaired with the others).

Both variants are defined in this script only (a patched trial draw, a
subclass); they draw the same random numbers in the same order as the
default, so a seed means the same trial initial states and the same
exploration coins in all three, and the comparison is paired.

Every 5-s snapshot is scored on the paper's X0; a run is *stuck* at time t
when its score is below −245. Printed: the stuck fraction at 100, 300 and
600 s with Wilson 95 % intervals, mean and median with 95 % intervals, exact
tests against the toolbox's 1 of 20 (Fisher) and between variants (exact
McNemar on the paired seeds), and where the stuck runs lose against the
saturated LQR per row x₁ and column x₂ of X0. Writes the JSON file (default
``benchmarks/online_seeds.json``) and the figures ``online_seeds.png`` and
``online_seeds_rows.png`` (default ``docs/figures``). ``--quick`` runs 6
seeds and writes nothing unless ``--out``/``--figures`` are given;
``--from-json`` reprints (and with ``--figures`` replots) a JSON file written
before.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

import lqrl  # noqa: E402
import lqrl.learning.executors as _executors  # noqa: E402
from lqrl.evaluation.scoring import discounted_returns  # noqa: E402
from lqrl.policies import Policy  # noqa: E402

HERE = Path(__file__).resolve().parent
DURATION = 600.0
THRESHOLD = -245.0
TIMES = (100.0, 300.0, 600.0)
VARIANTS = ("default", "step_epsilon", "early_stop", "default_spawned")
STOP_TOL = 0.01
#: The authors' toolbox (ApproxRL under Octave, same settings): stuck runs of 20.
TOOLBOX_STUCK, TOOLBOX_RUNS = 1, 20


# -- the two variants ---------------------------------------------------------------
def step_trial_draws(rng: np.random.Generator, plant: Any, problem: lqrl.Problem, start: int,
                     trial: int, eps0: float, decay: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`lqrl.learning.trials.trial_draws` with ε stepping once per simulated second.

    The same draws in the same order; only the ε-test differs:
    ``ε_k = ε0 ρ^⌊k dt⌋`` with ``ρ = decay^(1/dt)`` (the per-sample schedule's
    decay over one second, so ε again reaches 0.1 at 200 s), no floor.
    """
    x = plant.reset(rng.uniform(problem.state_low, problem.state_high))
    coins = rng.random(trial)
    random_actions = rng.integers(problem.n_actions, size=trial)
    per_second = round(1.0 / problem.dt)
    rho = decay ** per_second
    seconds = np.arange(start, start + trial) // per_second      # ⌊k dt⌋ in integers
    explore = coins < eps0 * rho ** seconds
    return x, random_actions, explore


class EarlyStopLSPI(lqrl.OnlineLSPI):
    """Online LSPI that keeps its policy fixed once an improvement changes θ
    by at most ``tol`` in the 2-norm (the toolbox's stopping rule)."""

    def __init__(self, problem: lqrl.Problem, tol: float = STOP_TOL) -> None:
        super().__init__(problem)
        self.tol = tol
        self.stopped_after: int | None = None     # improvements made before the stop
        self._n = 0

    def improve(self, theta: np.ndarray, policy: Policy) -> np.ndarray:
        """The greedy improvement, or ``policy``'s parameters once stopped."""
        if self.stopped_after is not None:
            return policy.parameters
        new = super().improve(theta, policy)
        self._n += 1
        if np.linalg.norm(new - policy.parameters) <= self.tol:
            self.stopped_after = self._n
        return new


# -- one run ------------------------------------------------------------------------
def run_one(variant: str, seed: int) -> dict[str, Any]:
    """Learn, score every snapshot, and the final policy's return per X0 state."""
    problem = lqrl.dc_motor_problem()
    stopped_at = None
    original = _executors.trial_draws
    try:
        if variant == "step_epsilon":
            _executors.trial_draws = step_trial_draws
        learner = EarlyStopLSPI(problem) if variant == "early_stop" else lqrl.OnlineLSPI(problem)
        source: int | np.random.Generator = seed
        if variant == "default_spawned":        # spawn key (1, s), as lqrl reproduce's
            source = np.random.default_rng(np.random.SeedSequence(0, spawn_key=(1, seed)))
        t0 = time.perf_counter()
        result = learner.learn(DURATION, seed=source)
        wall = time.perf_counter() - t0
    finally:
        _executors.trial_draws = original
    if variant == "early_stop" and learner.stopped_after is not None:
        stopped_at = learner.stopped_after * learner.config.k_theta * problem.dt
    times, scores = lqrl.learning_curve(problem, result)
    final = result.policy()
    per_state = discounted_returns(problem, problem.eval_states,
                                   lambda x: problem.saturate_input(final(x)),
                                   lqrl.horizon(problem))
    return {"variant": variant, "seed": seed, "times": times.tolist(), "scores": scores.tolist(),
            "per_state": per_state.tolist(), "pinned": pinned(problem, final).tolist(),
            "stopped_at": stopped_at, "wall_s": wall}


def pinned(problem: lqrl.Problem, policy: Policy) -> np.ndarray:
    """Per X0 state, the fraction of the scoring horizon the angle spends on a bound
    of the state box (the model saturates the state there)."""
    x = np.array(problem.eval_states, dtype=float)
    steps = lqrl.horizon(problem)
    on_bound = np.zeros(len(x))
    for _ in range(steps):
        u = problem.saturate_input(policy(x))
        x = np.clip(x @ problem.A.T + u @ problem.B.T, problem.state_low, problem.state_high)
        on_bound += (x[:, 0] <= problem.state_low[0]) | (x[:, 0] >= problem.state_high[0])
    return on_bound / steps


# -- statistics ---------------------------------------------------------------------
def wilson(k: int, n: int) -> tuple[float, float]:
    """Wilson 95 % interval of the proportion ``k / n``."""
    ci = stats.binomtest(k, n).proportion_ci(0.95, method="wilson")
    return float(ci.low), float(ci.high)


def mean_ci(x: np.ndarray) -> tuple[float, float, float]:
    """Mean and its t-based 95 % interval."""
    m = float(np.mean(x))
    h = float(stats.t.ppf(0.975, len(x) - 1) * stats.sem(x)) if len(x) > 1 else float("nan")
    return m, m - h, m + h


def median_ci(x: np.ndarray) -> tuple[float, float, float]:
    """Median and its distribution-free order-statistic interval (≥ 95 % for n ≥ 6)."""
    xs, n = np.sort(x), len(x)
    j = max(int(stats.binom.ppf(0.025, n, 0.5)), 1)     # 1-based rank of the lower bound
    return float(np.median(xs)), float(xs[j - 1]), float(xs[n - j])


def mcnemar_exact(a: np.ndarray, b: np.ndarray) -> dict[str, Any]:
    """Exact McNemar test of paired booleans: a binomial test on the discordant pairs."""
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(~a & b))
    n = only_a + only_b
    p = float(stats.binomtest(only_a, n, 0.5).pvalue) if n else 1.0
    return {"only_first": only_a, "only_second": only_b, "p": p}


def summarize(runs: list[dict[str, Any]], problem: lqrl.Problem,
              lqr_per_state: np.ndarray) -> dict[str, Any]:
    """Statistics of one variant's runs (sorted by seed)."""
    times = np.asarray(runs[0]["times"])
    scores = np.array([r["scores"] for r in runs])             # (runs, snapshots)
    n = len(runs)
    stuck_curve = (scores < THRESHOLD).mean(axis=0)
    out: dict[str, Any] = {"runs": n, "times": times.tolist(),
                           "stuck_fraction": stuck_curve.tolist(), "at": {}}
    for t in TIMES:
        i = int(np.argmin(np.abs(times - t)))
        s = scores[:, i]
        k = int(np.sum(s < THRESHOLD))
        fisher = stats.fisher_exact([[k, n - k], [TOOLBOX_STUCK, TOOLBOX_RUNS - TOOLBOX_STUCK]])
        out["at"][f"{t:g}"] = {
            "stuck": k, "stuck_fraction": k / n, "stuck_ci": wilson(k, n),
            "mean_ci": mean_ci(s), "median_ci": median_ci(s),
            "fisher_vs_toolbox_p": float(fisher.pvalue),
            "stuck_seeds": [r["seed"] for r, v in zip(runs, s) if v < THRESHOLD]}
    loss = np.array([r["per_state"] for r in runs]) - lqr_per_state   # (runs, 45)
    stuck = scores[:, -1] < THRESHOLD
    pin = np.array([r["pinned"] for r in runs])                   # (runs, 45)
    x0 = problem.eval_states
    rows, cols = np.unique(x0[:, 0]), np.unique(x0[:, 1])

    def by(mask: np.ndarray) -> dict[str, Any]:
        if not mask.any():
            return {"runs": 0}
        m = loss[mask]
        return {"runs": int(mask.sum()),
                "row_x1": rows.tolist(),
                "row_loss": [float(m[:, x0[:, 0] == v].mean()) for v in rows],
                "col_x2": cols.tolist(),
                "col_loss": [float(m[:, x0[:, 1] == v].mean()) for v in cols],
                "per_state_loss": m.mean(axis=0).round(3).tolist(),
                "row_pinned": [float(pin[mask][:, x0[:, 0] == v].mean()) for v in rows]}

    out["loss_vs_lqr"] = {"stuck": by(stuck), "not_stuck": by(~stuck)}
    out["final_scores"] = scores[:, -1].round(3).tolist()
    coarse = np.isclose(times % 25.0, 0.0)
    out["curve_times"] = times[coarse].tolist()
    out["curves"] = scores[:, coarse].round(1).tolist()        # per seed, every 25 s
    # how much a run's score still moves over its last 100 s (snapshot to snapshot)
    late = times >= DURATION - 100.0
    spread = scores[:, late].max(axis=1) - scores[:, late].min(axis=1)
    out["late_spread"] = {g: median_ci(spread[m]) if m.sum() >= 2 else None
                          for g, m in (("stuck", stuck), ("not_stuck", ~stuck))}
    blocks = [int(stuck[i:i + TOOLBOX_RUNS].sum()) for i in range(0, n - TOOLBOX_RUNS + 1,
                                                                      TOOLBOX_RUNS)]
    out["stuck_per_20_seeds"] = blocks
    out["wall_s_mean"] = float(np.mean([r["wall_s"] for r in runs]))
    stops = [r["stopped_at"] for r in runs]
    if any(s is not None for s in stops):
        stopped = [s for s in stops if s is not None]
        out["stopped"] = {"runs": len(stopped), "time_median": float(np.median(stopped)),
                          "time_min": float(np.min(stopped)),
                          "time_max": float(np.max(stopped))}
    return out


# -- reporting ----------------------------------------------------------------------
def print_tables(summary: dict[str, Any]) -> None:
    """The stuck fractions, means, medians and the per-row and per-column losses."""
    var = summary["variants"]
    print(f"\nStuck (score < {THRESHOLD:g}) of {var['default']['runs']} runs; "
          f"toolbox {TOOLBOX_STUCK} of {TOOLBOX_RUNS}")
    print(f"{'variant':14s} {'t (s)':>6s} {'stuck':>6s} {'Wilson 95 %':>16s} "
          f"{'Fisher p':>9s} {'mean [95 % CI]':>28s} {'median [95 % CI]':>28s}")
    for name, v in var.items():
        for t, a in v["at"].items():
            lo, hi = a["stuck_ci"]
            m, ml, mh = a["mean_ci"]
            d, dl, dh = a["median_ci"]
            print(f"{name:14s} {t:>6s} {a['stuck']:>6d} {f'[{lo:.2f}, {hi:.2f}]':>16s} "
                  f"{a['fisher_vs_toolbox_p']:>9.3f} "
                  f"{f'{m:.1f} [{ml:.1f}, {mh:.1f}]':>28s} {f'{d:.1f} [{dl:.1f}, {dh:.1f}]':>28s}")
    print("\nPaired against default (exact McNemar on the stuck indicator)")
    for key, c in summary["paired_vs_default"].items():
        print(f"  {key:22s} stuck only in default: {c['only_first']:3d}, only in variant: "
              f"{c['only_second']:3d}, p = {c['p']:.3f}")
    for key, c in summary.get("unpaired_vs_default", {}).items():
        print(f"  {key:22s} Fisher (unpaired seeds) p = {c['fisher_p']:.3f}")
    for name, v in var.items():
        if "stopped" in v:
            s = v["stopped"]
            print(f"\n{name}: {s['runs']} runs stopped, at {s['time_min']:.1f}–{s['time_max']:.1f}"
                  f" s (median {s['time_median']:.1f} s)")
    print("\nStuck at 600 s per block of 20 consecutive seeds; range of the score over "
          "the last 100 s (median [95 % CI])")
    for name, v in var.items():
        ls = v["late_spread"]
        txt = "  ".join(f"{g}: {c[0]:.1f} [{c[1]:.1f}, {c[2]:.1f}]" for g, c in ls.items() if c)
        print(f"  {name:13s} blocks {v['stuck_per_20_seeds']}  {txt}")
    print("\nFinal policy minus saturated LQR, mean return per X0 row x1 / column x2")
    for name, v in var.items():
        for group in ("stuck", "not_stuck"):
            g = v["loss_vs_lqr"][group]
            if not g["runs"]:
                continue
            rows = "  ".join(f"{x:+.2f}:{y:7.1f}" for x, y in zip(g["row_x1"], g["row_loss"]))
            cols = "  ".join(f"{x:+.1f}:{y:6.1f}" for x, y in zip(g["col_x2"], g["col_loss"]))
            print(f"  {name:13s} {group:9s} ({g['runs']:3d} runs) rows  {rows}")
            print(f"  {'':13s} {'':9s} {'':11s} cols  {cols}")
            if "row_pinned" in g:
                pins = "  ".join(f"{x:+.2f}:{y:7.2f}" for x, y in zip(g["row_x1"],
                                                                    g["row_pinned"]))
                print(f"  {'':13s} {'':9s} {'':11s} time on an angle bound, rows  {pins}")


def plot(summary: dict[str, Any], figures: Path) -> None:
    """online_seeds.png (stuck fraction over time) and online_seeds_rows.png (loss per row)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for name, v in summary["variants"].items():
        t, f = np.asarray(v["times"]), np.asarray(v["stuck_fraction"])
        n = v["runs"]
        ci = np.array([wilson(round(x * n), n) for x in f])
        line, = ax.plot(t, f, label=f"{name} ({n} seeds)")
        ax.fill_between(t, ci[:, 0], ci[:, 1], color=line.get_color(), alpha=0.15, lw=0)
    lo, hi = wilson(TOOLBOX_STUCK, TOOLBOX_RUNS)
    ax.errorbar([600.0], [TOOLBOX_STUCK / TOOLBOX_RUNS], yerr=[[TOOLBOX_STUCK / TOOLBOX_RUNS - lo],
                [hi - TOOLBOX_STUCK / TOOLBOX_RUNS]], fmt="ks", capsize=4,
                label="toolbox at 600 s (20 seeds)")
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel(f"fraction of runs below {THRESHOLD:g}")
    ax.set_ylim(0, 1)
    ax.set_xlim(0, DURATION + 10)
    ax.legend(fontsize=8)
    ax.set_title("Online LSPI on the DC motor: runs stuck (Wilson 95 %)", fontsize=10)
    fig.tight_layout()
    fig.savefig(figures / "online_seeds.png", dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(8.4, 3.6))
    for c, (name, v) in enumerate(summary["variants"].items()):
        for group, style in (("stuck", "-o"), ("not_stuck", ":x")):
            g = v["loss_vs_lqr"][group]
            if not g["runs"]:
                continue
            lab = f"{name}, {group.replace('_', ' ')} ({g['runs']})"
            axes[0].plot(g["row_x1"], g["row_loss"], style, color=f"C{c}", label=lab)
            axes[1].plot(g["col_x2"], g["col_loss"], style, color=f"C{c}", label=lab)
    axes[0].set_xlabel("x₁ of the X0 row (rad)")
    axes[1].set_xlabel("x₂ of the X0 column (rad/s)")
    axes[0].set_ylabel("return − saturated LQR's")
    for a in axes:
        a.axhline(0, color="k", lw=0.5)
    axes[0].legend(fontsize=7)
    fig.suptitle("Final policy against the saturated LQR, mean over runs", fontsize=10)
    fig.tight_layout()
    fig.savefig(figures / "online_seeds_rows.png", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="6 seeds, nothing written by default")
    ap.add_argument("--seeds", type=int, default=100, help="seeds 0 .. N-1 (100)")
    ap.add_argument("--seed-list", type=int, nargs="+", default=None,
                    help="run these seeds instead of 0 .. N-1 (a diagnosis; nothing written "
                         "by default)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    ap.add_argument("--out", type=Path, default=None,
                    help="JSON file (default benchmarks/online_seeds.json, none with --quick)")
    ap.add_argument("--figures", type=Path, default=None,
                    help="figure folder (default docs/figures, none with --quick)")
    ap.add_argument("--merge", action="store_true",
                    help="add the variants run to those already in the JSON file")
    ap.add_argument("--from-json", type=Path, default=None,
                    help="print and plot a JSON file written before, without running")
    args = ap.parse_args(argv)
    if args.from_json is not None:
        summary = json.loads(args.from_json.read_text())
        print_tables(summary)
        if args.figures is not None:
            plot(summary, args.figures)
        return 0
    seeds = args.seed_list or list(range(6 if args.quick else args.seeds))
    n = len(seeds)
    if n < 2:
        ap.error(f"--seeds: expected at least 2 seeds, got {n}")
    scratch = args.quick or args.seed_list is not None
    out = args.out or (None if scratch else HERE / "online_seeds.json")
    figures = args.figures or (None if scratch else HERE.parent / "docs" / "figures")

    problem = lqrl.dc_motor_problem()
    lqr = lqrl.discounted_lqr(problem)
    lqr_per_state = discounted_returns(problem, problem.eval_states,
                                       lambda x: lqr.policy(x, problem), lqrl.horizon(problem))
    jobs = [(v, s) for v in args.variants for s in seeds]
    t0 = time.perf_counter()
    runs: dict[str, list[dict[str, Any]]] = {v: [] for v in args.variants}
    with ProcessPoolExecutor(args.workers) as pool:
        for i, r in enumerate(pool.map(run_one, *zip(*jobs))):
            runs[r["variant"]].append(r)
            if (i + 1) % 20 == 0 or i + 1 == len(jobs):
                print(f"  {i + 1}/{len(jobs)} runs, {time.perf_counter() - t0:.0f} s",
                      file=sys.stderr)
    summary: dict[str, Any] = {
        "command": "python benchmarks/online_seeds.py " + " ".join(
            sys.argv[1:] if argv is None else argv),
        "duration_s": DURATION, "threshold": THRESHOLD, "seeds": seeds,
        "toolbox": {"stuck": TOOLBOX_STUCK, "runs": TOOLBOX_RUNS},
        "lqr_score": float(np.mean(lqr_per_state)),
        "lqr_per_state": lqr_per_state.round(3).tolist(),
        "variants": {v: summarize(sorted(rs, key=lambda r: r["seed"]), problem, lqr_per_state)
                     for v, rs in runs.items()},
        "wall_time_s": time.perf_counter() - t0,
        "platform": {"python": platform.python_version(), "numpy": np.__version__,
                     "lqrl": lqrl.__version__, "workers": args.workers}}
    summary["paired_vs_default"] = {}
    if args.merge and out is not None and out.exists():
        old = json.loads(out.read_text())
        old["variants"].update(summary["variants"])
        old["wall_time_s"] = old.get("wall_time_s", 0.0) + summary["wall_time_s"]
        old["commands"] = [*old.get("commands", [old["command"]]), summary["command"]]
        summary = old
    elif "default" in runs:
        base = {t: np.array(summary["variants"]["default"]["at"][f"{t:g}"]["stuck_seeds"])
                for t in TIMES}
        for v in args.variants:
            if v in ("default", "default_spawned"):
                continue
            for t in TIMES:
                a = np.isin(sorted(seeds), base[t])
                b = np.isin(sorted(seeds), summary["variants"][v]["at"][f"{t:g}"]["stuck_seeds"])
                summary["paired_vs_default"][f"{v} at {t:g} s"] = mcnemar_exact(a, b)
    var = summary["variants"]
    if "default" in var and "default_spawned" in var:
        for t in TIMES:
            a, b = var["default"]["at"][f"{t:g}"], var["default_spawned"]["at"][f"{t:g}"]
            table = [[a["stuck"], var["default"]["runs"] - a["stuck"]],
                     [b["stuck"], var["default_spawned"]["runs"] - b["stuck"]]]
            summary.setdefault("unpaired_vs_default", {})[f"default_spawned at {t:g} s"] = {
                "fisher_p": float(stats.fisher_exact(table).pvalue)}
    print_tables(summary)
    print(f"\nsaturated LQR: {summary['lqr_score']:.1f}; wall time "
          f"{summary['wall_time_s']:.0f} s")
    if out is not None:
        out.write_text(json.dumps(summary, indent=1) + "\n")
        print(f"wrote {out}")
    if figures is not None:
        plot(summary, figures)
        print(f"wrote {figures / 'online_seeds.png'}, {figures / 'online_seeds_rows.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
