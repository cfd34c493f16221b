"""Where learning beats the model: pendulum swing-up and a mismatched DC motor.

Usage::

    python benchmarks/nonlinear_study.py [--quick] [--runs N] [--workers W]
        [--pendulum-duration S] [--motor-duration S] [--only pendulum|motor]
        [--out FILE.json] [--figures DIR] [--replot]

Two studies, each a set of learner variants run with seeds from
``numpy.random.SeedSequence(0).spawn(runs)`` (the same seeds for every
variant) in a ``ProcessPoolExecutor``:

``pendulum``
    ``pendulum_swingup`` learned and scored on its nonlinear plant: plain
    online LSPI, the monotone learner with monotonicity imposed only near the
    upright (regional prior) and LQR-plus-learning with the same regional
    prior (monotonicity everywhere is refused: the angle is periodic), with the
    study's settings (3-s trials, a decision every sample), against u = 0, the
    saturated LQR and the energy swing-up of
    :func:`lqrl.problems.pendulum.energy_swingup_policy`.
``motor``
    The paper's DC motor problem (nominal model) learned and scored on a
    mismatched plant: inertia × 5 and Coulomb friction ``τ_c tanh(ω/ω_s)``;
    nominal LQR, true-model LQR, LQR-plus-learning (with and without the LQR
    Q-function prior, ``init="lqr"``, and with five discrete actions) and the
    monotone learner.

Prints the tables, writes every curve and figure to the JSON file (default
``benchmarks/nonlinear_study.json``) and the figures
``nonlinear_pendulum.png`` and ``nonlinear_motor.png`` (default
``docs/figures``); ``--replot`` only redraws them from the JSON. ``--quick``
runs 2 seeds of short runs (a smoke test; its figures mean nothing).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import control  # noqa: E402
import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

import lqrl  # noqa: E402
from lqrl.plants.nonlinear import NonlinearPlant  # noqa: E402
from lqrl.problems.dc_motor import DCMotorParameters, dc_motor_problem  # noqa: E402
from lqrl.problems.pendulum import energy_swingup_policy  # noqa: E402
from lqrl.training import TrainConfig, package_versions, run_experiment  # noqa: E402

HERE = Path(__file__).resolve().parent
DOWN = np.array([[-math.pi, 0.0]])

#: Near-upright region of the regional monotonicity prior (angle ±0.6 rad,
#: speed ±10 rad/s), widened by one grid step.
UPRIGHT_REGION = ((-0.6, -10.0), (0.6, 10.0))

#: Swing-up criterion: |α| below this (rad) for the last ``BALANCE_S`` of a
#: ``ROLLOUT_S`` rollout from hanging down at rest.
BALANCE_ANGLE, BALANCE_S, ROLLOUT_S = 0.2, 1.0, 5.0

#: The mismatched motor: inertia factor, Coulomb torque (N m), tanh speed scale (rad/s),
#: RK4 substeps per 5-ms sample (the tanh slope tau_c / (J w_s) needs them).
INERTIA_FACTOR, COULOMB_TORQUE, COULOMB_SPEED, MOTOR_SUBSTEPS = 5.0, 5e-3, 0.05, 4


def pendulum_variants(duration: float) -> dict[str, tuple[str, lqrl.LSPIConfig]]:
    """Learner variants of the pendulum study: name -> (algorithm, settings)."""
    base = dict(sizes=(11, 11), trial_length=3.0, epsilon_final_time=duration / 3,
                snapshot_interval=max(duration / 30, 1.0))
    regional = dict(region=UPRIGHT_REGION, region_margin=1.0)
    return {
        "online": ("online", lqrl.LSPIConfig(**base)),
        "monotone_regional": ("monotone", lqrl.LSPIConfig(**base, **regional)),
        "lqr_plus_regional": ("monotone", lqrl.LSPIConfig(**base, **regional,
                                                           policy="lqr+rbf")),
    }


def motor_variants(duration: float) -> dict[str, tuple[str, lqrl.LSPIConfig]]:
    """Learner variants of the mismatched-motor study."""
    base = dict(sizes=(9, 9), epsilon_final_time=duration / 3,
                snapshot_interval=max(duration / 30, 1.0))
    return {
        "lqr_plus": ("monotone", lqrl.LSPIConfig(**base, policy="lqr+rbf")),
        "lqr_plus_lqr_init": ("monotone", lqrl.LSPIConfig(**base, policy="lqr+rbf",
                                                           init="lqr")),
        "lqr_plus_5_actions": ("monotone", lqrl.LSPIConfig(**base, policy="lqr+rbf")),
        "monotone": ("monotone", lqrl.LSPIConfig(**base)),
    }


#: Motor variants whose Q-function uses other discrete actions than {-10, 0, 10} V
#: (finer levels let it represent smaller corrections of the LQR).
MOTOR_ACTIONS: dict[str, tuple[float, ...]] = {"lqr_plus_5_actions": (-10.0, -5.0, 0.0, 5.0, 10.0)}


def mismatched_motor_system(params: DCMotorParameters | None = None) -> control.NonlinearIOSystem:
    """The DC motor with inertia × :data:`INERTIA_FACTOR` and Coulomb friction.

    ``J' ω̇ = -(b + K²/R) ω - τ_c tanh(ω/ω_s) + (K/R) u`` with ``J' = 5 J``,
    ``τ_c`` = 5 mN m and ``ω_s`` = 0.05 rad/s (a smooth sign: within 1 % of
    ``τ_c sign(ω)`` for ``|ω| > 0.13`` rad/s).
    """
    p = params or DCMotorParameters()
    inertia = INERTIA_FACTOR * p.J
    damping, gain = p.b + p.K**2 / p.R, p.K / p.R

    def rhs(t: float, x: np.ndarray, u: np.ndarray, params: dict) -> np.ndarray:
        friction = COULOMB_TORQUE * np.tanh(x[1] / COULOMB_SPEED)
        return np.array([x[1], (-damping * x[1] - friction + gain * u[0]) / inertia])

    return control.nlsys(rhs, None, states=["angle", "velocity"], inputs=["voltage"],
                         outputs=["angle", "velocity"], name="mismatched_dc_motor")


def mismatched_motor_plant(problem: lqrl.Problem) -> NonlinearPlant:
    """:func:`mismatched_motor_system` with the DC motor problem's boxes and dt."""
    return NonlinearPlant(mismatched_motor_system(), problem.state_low, problem.state_high,
                          problem.input_low, problem.input_high, problem.dt, method="rk4",
                          substeps=MOTOR_SUBSTEPS)


def _sat_lqr(problem: lqrl.Problem, gain: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    lo, hi = problem.input_low, problem.input_high
    return lambda x: np.clip(np.atleast_2d(x) @ gain.T, lo, hi)


def swing_up_trajectory(problem: lqrl.Problem, policy: Callable[[np.ndarray], np.ndarray],
                        duration: float = ROLLOUT_S) -> np.ndarray:
    """States (K+1, 2) of ``policy`` on the pendulum's plant from hanging down at rest."""
    with problem.plant() as plant:
        x = plant.reset(DOWN[0].copy())
        xs = [x]
        for _ in range(round(duration / problem.dt)):
            u = problem.saturate_input(np.reshape(policy(x[None, :]), (1, 1)))[0]
            x = plant.step(u)
            xs.append(x)
    return np.array(xs)


def swings_up(problem: lqrl.Problem, policy: Callable[[np.ndarray], np.ndarray]) -> bool:
    """Whether |α| < :data:`BALANCE_ANGLE` over the last :data:`BALANCE_S` of the rollout."""
    xs = swing_up_trajectory(problem, policy)
    last = round(BALANCE_S / problem.dt)
    return bool(np.all(np.abs(xs[-last:, 0]) < BALANCE_ANGLE))


def _run_one(task: tuple[str, str, str, dict[str, Any], float, np.random.SeedSequence]
             ) -> dict[str, Any]:
    """One learning run (in a worker process): learn on the plant, score there."""
    study, name, algorithm, lspi_dict, duration, seed = task
    lspi = lqrl.LSPIConfig.from_dict(lspi_dict)
    if study == "pendulum":
        problem = lqrl.get_problem("pendulum_swingup")
        plant = problem.plant()
    else:
        problem = (dc_motor_problem(actions=MOTOR_ACTIONS[name]) if name in MOTOR_ACTIONS
                   else dc_motor_problem())
        plant = mismatched_motor_plant(problem)
    t0 = time.perf_counter()
    res = run_experiment(TrainConfig(algorithm=algorithm, duration=duration, lspi=lspi,
                                     problem=problem.name, score_on="plant"),
                         problem, plant, seed=seed)
    wall = time.perf_counter() - t0
    out: dict[str, Any] = {"variant": name, "seed": list(seed.spawn_key),
                           "times": res.times.tolist(), "scores": res.scores_plant.tolist(),
                           "wall_learn_s": res.learning.wall_time_s, "wall_total_s": wall}
    if study == "pendulum":
        down = lqrl.learning_curve(problem, res.learning, x0=DOWN, plant=plant)[1]
        out["scores_down"] = down.tolist()
        out["swings_up"] = swings_up(problem, res.learning.policy())
    plant.close()
    return out


def _ci(values: np.ndarray) -> tuple[float, float]:
    """Mean and half-width of its 95 % Student-t confidence interval."""
    v = np.asarray(values, dtype=float)
    if len(v) < 2:
        return float(v.mean()), float("nan")
    half = stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v))
    return float(v.mean()), float(half)


def time_to_within(times: np.ndarray, curve: np.ndarray, fraction: float) -> float:
    """First time after which ``curve`` stays within ``fraction`` of its final value."""
    final = curve[-1]
    outside = np.abs(curve - final) > fraction * abs(final)
    if not outside.any():
        return float(times[0])
    last = int(np.flatnonzero(outside)[-1])
    return float(times[min(last + 1, len(times) - 1)])


def _bootstrap_times(times: np.ndarray, curves: np.ndarray, fraction: float,
                     rng: np.random.Generator, n_boot: int = 2000) -> np.ndarray:
    idx = rng.integers(0, len(curves), (n_boot, len(curves)))
    return np.array([time_to_within(times, curves[i].mean(axis=0), fraction) for i in idx])


def summarise(runs: list[dict[str, Any]], key: str = "scores") -> dict[str, Any]:
    """Final-score CI, times to 5 % / 1 % of the mean curve's final value (bootstrap CI)."""
    times = np.asarray(runs[0]["times"])
    curves = np.array([r[key] for r in runs])
    mean, half = _ci(curves[:, -1])
    out: dict[str, Any] = {"runs": len(runs), "final_mean": mean, "final_ci95": half,
                           "final_min": float(curves[:, -1].min()),
                           "mean_curve": curves.mean(axis=0).tolist()}
    wall_per_s = float(np.mean([r["wall_learn_s"] for r in runs])) / float(times[-1])
    rng = np.random.default_rng(0)
    for frac, label in ((0.05, "5pct"), (0.01, "1pct")):
        t = time_to_within(times, curves.mean(axis=0), frac)
        boot = _bootstrap_times(times, curves, frac, rng) if len(runs) > 1 else np.array([t])
        out[f"t_{label}_s"] = t
        out[f"t_{label}_ci95"] = [float(np.percentile(boot, 2.5)),
                                  float(np.percentile(boot, 97.5))]
        out[f"t_{label}_wall_s"] = t * wall_per_s
    out["wall_learn_s_per_sim_s"] = wall_per_s
    return out


def _difference_ci(a: list[dict[str, Any]], b: list[dict[str, Any]], fraction: float
                   ) -> dict[str, float]:
    """Bootstrap CI of ``t(a) - t(b)`` for the time to ``fraction`` of the final value
    (runs paired by seed)."""
    times = np.asarray(a[0]["times"])
    ca, cb = np.array([r["scores"] for r in a]), np.array([r["scores"] for r in b])
    rng = np.random.default_rng(1)
    idx = rng.integers(0, len(ca), (2000, len(ca)))
    d = np.array([time_to_within(times, ca[i].mean(0), fraction)
                  - time_to_within(times, cb[i].mean(0), fraction) for i in idx])
    return {"mean": float(d.mean()), "lo": float(np.percentile(d, 2.5)),
            "hi": float(np.percentile(d, 97.5))}


#: Pairs whose times to 5 % / 1 % of the final value are compared (first minus second).
TIME_PAIRS: tuple[tuple[str, str], ...] = (
    ("monotone_regional", "online"),
    ("lqr_plus_regional", "online"), ("lqr_plus_regional", "monotone_regional"))


def time_differences(grouped: dict[str, list[dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    """Bootstrap CIs of the differences in time to 5 % and 1 % for :data:`TIME_PAIRS`."""
    return {f"{a} - {b}": {f"t_{lab}": _difference_ci(grouped[a], grouped[b], f)
                           for f, lab in ((0.05, "5pct"), (0.01, "1pct"))}
            for a, b in TIME_PAIRS if a in grouped and b in grouped}


def pendulum_references() -> dict[str, dict[str, Any]]:
    """Scores of u = 0, the saturated LQR and the energy swing-up on the pendulum's plant."""
    problem = lqrl.get_problem("pendulum_swingup")
    policies = {"zero": lambda x: np.zeros((np.atleast_2d(x).shape[0], 1)),
                "saturated_lqr": _sat_lqr(problem, lqrl.discounted_lqr(problem).L),
                "energy_swingup": energy_swingup_policy(problem)}
    out = {}
    for name, pol in policies.items():
        xs = swing_up_trajectory(problem, pol)
        near = np.flatnonzero(np.abs(xs[:, 0]) < BALANCE_ANGLE)
        out[name] = {"grid": lqrl.score(problem, pol), "down": lqrl.score(problem, pol, x0=DOWN),
                     "swings_up": swings_up(problem, pol),
                     "first_near_upright_s": float(near[0] * problem.dt) if near.size else None}
    return out


def motor_references() -> dict[str, float]:
    """Nominal and true-model LQR scored on the mismatched plant."""
    problem = dc_motor_problem()
    true_problem = dc_motor_problem(DCMotorParameters(
        J=INERTIA_FACTOR * DCMotorParameters().J))
    out = {}
    with mismatched_motor_plant(problem) as plant:
        for name, prob in (("nominal_lqr", problem), ("true_model_lqr", true_problem)):
            gain = lqrl.discounted_lqr(prob).L
            out[name] = lqrl.score(problem, _sat_lqr(problem, gain), plant=plant)
            out[f"{name}_gain"] = gain.ravel().tolist()
        out["nominal_lqr_on_model"] = lqrl.score(problem, _sat_lqr(
            problem, lqrl.discounted_lqr(problem).L))
    return out


def _run_study(study: str, variants: dict[str, tuple[str, lqrl.LSPIConfig]], duration: float,
               runs: int, workers: int) -> dict[str, list[dict[str, Any]]]:
    seeds = np.random.SeedSequence(0).spawn(runs)
    tasks = [(study, name, alg, cfg.to_dict(), duration, s)
             for name, (alg, cfg) in variants.items() for s in seeds]
    with ProcessPoolExecutor(workers) as pool:
        results = list(pool.map(_run_one, tasks))
    grouped: dict[str, list[dict[str, Any]]] = {name: [] for name in variants}
    for r in results:
        grouped[r["variant"]].append(r)
    return grouped


def _plot(path: Path, title: str, grouped: dict[str, list[dict[str, Any]]],
          references: dict[str, float], zoom: tuple[float, float] | None = None,
          key: str = "scores") -> None:
    """Mean learning curves with 95 % t bands and reference lines; with ``zoom``, a second
    panel restricted to that score range."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = 2 if zoom else 1
    fig, axes = plt.subplots(1, panels, figsize=(6.5 * panels, 4.2), squeeze=False)
    for j, ax in enumerate(axes[0]):
        for name, runs in grouped.items():
            t = np.asarray(runs[0]["times"])
            c = np.array([r[key] for r in runs])
            m = c.mean(axis=0)
            half = (stats.t.ppf(0.975, len(c) - 1) * c.std(axis=0, ddof=1) / math.sqrt(len(c))
                    if len(c) > 1 else np.zeros_like(m))
            (line,) = ax.plot(t, m, label=f"{name} (n={len(c)})")
            ax.fill_between(t, m - half, m + half, color=line.get_color(), alpha=0.2)
        for i, (name, value) in enumerate(references.items()):
            ax.axhline(value, ls="--", lw=1, color=f"C{i + len(grouped)}", label=name)
        ax.set_xlabel("simulated learning time (s)")
        ax.set_ylabel("score (mean discounted return)")
        ax.grid(alpha=0.3)
        if j == 1 and zoom:
            ax.set_ylim(*zoom)
            ax.set_title("zoom")
        else:
            ax.set_title(title)
            ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_pendulum(record: dict[str, Any], figures: Path) -> None:
    """``nonlinear_pendulum.png`` from the pendulum study's record."""
    refs = record["references"]
    grouped = {n: v["runs"] for n, v in record["variants"].items()}
    _plot(figures / "nonlinear_pendulum.png", "Pendulum swing-up, scored on the nonlinear plant",
          grouped, {"saturated LQR": refs["saturated_lqr"]["grid"],
                    "energy swing-up": refs["energy_swingup"]["grid"]}, zoom=(-1700.0, -1500.0))


def plot_motor(record: dict[str, Any], figures: Path) -> None:
    """``nonlinear_motor.png`` from the motor study's record."""
    refs = record["references"]
    grouped = {n: v["runs"] for n, v in record["variants"].items()}
    _plot(figures / "nonlinear_motor.png", "DC motor: nominal model, mismatched plant",
          grouped, {"nominal LQR": refs["nominal_lqr"], "true-model LQR": refs["true_model_lqr"]},
          zoom=(refs["nominal_lqr"] - 3.0, refs["true_model_lqr"] + 1.0))


def _command(argv: list[str] | None = None) -> str:
    """The command line, without the output paths (nothing machine-specific in the JSON)."""
    args, kept = list(sys.argv[1:] if argv is None else argv), []
    while args:
        arg = args.pop(0)
        if arg in ("--out", "--figures"):
            args = args[1:]
        elif not arg.startswith(("--out=", "--figures=")):
            kept.append(arg)
    return " ".join(["python benchmarks/nonlinear_study.py", *kept])


def _fmt(summary: dict[str, Any]) -> str:
    return (f"final {summary['final_mean']:9.2f} ± {summary['final_ci95']:6.2f}  "
            f"t5% {summary['t_5pct_s']:6.1f} s {summary['t_5pct_ci95']}  "
            f"t1% {summary['t_1pct_s']:6.1f} s {summary['t_1pct_ci95']}  "
            f"wall/sim {summary['wall_learn_s_per_sim_s']:.3f}")


def pendulum_study(runs: int, duration: float, workers: int, figures: Path) -> dict[str, Any]:
    """The pendulum study; prints its tables and returns its JSON record."""
    refs = pendulum_references()
    for name, r in refs.items():
        print(f"pendulum reference {name:15s} grid {r['grid']:9.2f}  down {r['down']:9.2f}  "
              f"swings up: {r['swings_up']}")
    variants = pendulum_variants(duration)
    grouped = _run_study("pendulum", variants, duration, runs, workers)
    out: dict[str, Any] = {"command": _command(), "duration_s": duration, "references": refs,
                           "settings": {n: {"algorithm": a, "lspi": c.to_dict()}
                                        for n, (a, c) in variants.items()},
                           "variants": {}}
    for name, rs in grouped.items():
        s_grid, s_down = summarise(rs), summarise(rs, "scores_down")
        up = sum(r["swings_up"] for r in rs)
        beats = sum(r["scores"][-1] > refs["saturated_lqr"]["grid"] for r in rs)
        out["variants"][name] = {"grid": s_grid, "down": s_down, "swings_up": up,
                                 "beats_saturated_lqr_on_grid": beats, "runs": rs}
        print(f"pendulum {name:20s} grid: {_fmt(s_grid)}")
        print(f"{'':29s}down: final {s_down['final_mean']:9.2f} ± {s_down['final_ci95']:6.2f}"
              f"  swings up {up}/{len(rs)}  beats sat. LQR on grid {beats}/{len(rs)}")
    if runs > 1:
        out["time_differences"] = time_differences(grouped)
        for pair, d in out["time_differences"].items():
            print(f"time to 5 % / 1 %, {pair}: {d}")
    plot_pendulum(out, figures)
    return out


def motor_study(runs: int, duration: float, workers: int, figures: Path) -> dict[str, Any]:
    """The mismatched-motor study; prints its tables and returns its JSON record."""
    refs = motor_references()
    print(f"motor nominal LQR {refs['nominal_lqr']:.3f}  true-model LQR "
          f"{refs['true_model_lqr']:.3f} (on the plant)")
    variants = motor_variants(duration)
    grouped = _run_study("motor", variants, duration, runs, workers)
    gap = refs["true_model_lqr"] - refs["nominal_lqr"]
    out: dict[str, Any] = {"command": _command(), "duration_s": duration, "references": refs,
                           "plant": {"inertia_factor": INERTIA_FACTOR,
                                     "coulomb_torque_Nm": COULOMB_TORQUE,
                                     "coulomb_speed_rad_s": COULOMB_SPEED,
                                     "rk4_substeps": MOTOR_SUBSTEPS},
                           "settings": {n: {"algorithm": a, "lspi": c.to_dict()}
                                        for n, (a, c) in variants.items()},
                           "variants": {}}
    for name, rs in grouped.items():
        s = summarise(rs)
        curves = np.array([r["scores"] for r in rs])
        below = int(np.sum(curves[:, -1] < refs["nominal_lqr"]))
        ever_below = int(np.sum(np.any(curves < refs["nominal_lqr"] - 1e-9, axis=1)))
        closed = (s["final_mean"] - refs["nominal_lqr"]) / gap if gap else float("nan")
        out["variants"][name] = {"summary": s, "ends_below_nominal": below,
                                 "ever_below_nominal": ever_below,
                                 "gap_closed_fraction": closed, "runs": rs}
        print(f"motor {name:10s} {_fmt(s)}  ends below nominal {below}/{len(rs)}  "
              f"gap closed {closed:.2f}")
    plot_motor(out, figures)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 short runs per variant")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--pendulum-duration", type=float, default=300.0)
    ap.add_argument("--motor-duration", type=float, default=200.0)
    ap.add_argument("--only", choices=("pendulum", "motor"))
    ap.add_argument("--replot", action="store_true",
                    help="only redraw the figures from the JSON file")
    ap.add_argument("--out", type=Path, default=HERE / "nonlinear_study.json")
    ap.add_argument("--figures", type=Path, default=HERE.parent / "docs" / "figures")
    args = ap.parse_args(argv)
    if args.replot:
        old = json.loads(args.out.read_text(encoding="utf-8"))
        if "pendulum" in old:
            plot_pendulum(old["pendulum"], args.figures)
        if "motor" in old:
            plot_motor(old["motor"], args.figures)
        return 0
    if args.quick:
        args.runs, args.pendulum_duration, args.motor_duration = 2, 12.0, 12.0
    record: dict[str, Any] = {"command": _command(argv),
                              "runs": args.runs, "seeds": "numpy.random.SeedSequence(0).spawn",
                              "machine": {"cpus": os.cpu_count(),
                                          "python": platform.python_version()},
                              "versions": package_versions()}
    if args.out.exists():          # keep the other study's results when running one
        old = json.loads(args.out.read_text(encoding="utf-8"))
        record.update({k: old[k] for k in ("pendulum", "motor") if k in old})
    t0 = time.perf_counter()
    if args.only in (None, "pendulum"):
        record["pendulum"] = pendulum_study(args.runs, args.pendulum_duration, args.workers,
                                            args.figures)
    if args.only in (None, "motor"):
        record["motor"] = motor_study(args.runs, args.motor_duration, args.workers,
                                      args.figures)
    record["wall_s"] = time.perf_counter() - t0
    args.out.write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {args.out} in {record['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
