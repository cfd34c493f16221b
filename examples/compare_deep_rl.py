"""Deep RL (Stable-Baselines3 SAC and DQN) against lqrl's learners on the DC motor.

Both deep-RL agents learn on ``lqrl/DCMotor-v0`` (:mod:`lqrl.envs`): the
paper's DC motor, 1.5-s trials from uniformly random initial states, reward
``-x^T Q x - u^T R u``, discount γ = 0.95 -- the task lqrl's online LSPI
learns. SAC acts with continuous voltages in [-10, 10] V; DQN with the three
discrete actions {-10, 0, 10} V (``discrete=True``). Every ``--eval-every``
steps (default 5,000 = 25 s of simulated interaction) the deterministic agent
is scored with lqrl's own scorer (:func:`lqrl.score`, the paper's 45 initial
states), and the curves are plotted against the samples used, beside the
learning curves of online LSPI and online LSPI with monotone policies over the
same number of samples.

Needs the optional extra Stable-Baselines3 (and PyTorch; the CPU build is
enough): ``pip install "lqrl[gym]" stable-baselines3``. Not run in CI: SAC
needs on the order of a thousand CPU-seconds for 100,000 steps.

Usage::

    python examples/compare_deep_rl.py --steps 20000 --out deep_rl
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

import lqrl


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Command-line options of the example."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000,
                        help="environment steps per agent (default 100000)")
    parser.add_argument("--eval-every", type=int, default=5_000,
                        help="steps between scores (default 5000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--agents", default="sac,dqn", help="comma-separated: sac, dqn")
    parser.add_argument("--out", type=Path, default=Path("deep_rl"),
                        help="output folder (default deep_rl)")
    return parser.parse_args(argv)


def require_sb3() -> Any:
    """Stable-Baselines3, or an error naming the install command."""
    try:
        import stable_baselines3
    except ImportError as exc:
        raise lqrl.DependencyError(
            f"this example needs Stable-Baselines3 ({exc}); install it with "
            "'pip install \"lqrl[gym]\" stable-baselines3'") from exc
    return stable_baselines3


def deep_rl_curve(agent: str, steps: int, every: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Train ``agent`` and score it with :func:`lqrl.score` every ``every`` steps."""
    import gymnasium
    from stable_baselines3.common.callbacks import BaseCallback

    import lqrl.envs  # registers lqrl/DCMotor-v0

    sb3 = require_sb3()
    discrete = agent == "dqn"
    env = gymnasium.make("lqrl/DCMotor-v0", discrete=discrete)
    problem = env.unwrapped.problem
    cls = sb3.DQN if discrete else sb3.SAC
    model = cls("MlpPolicy", env, gamma=problem.gamma, seed=seed, verbose=0)

    def act(x: np.ndarray) -> np.ndarray:
        a, _ = model.predict(x, deterministic=True)
        return problem.actions[np.asarray(a, dtype=int)] if discrete else np.reshape(
            a, (len(x), problem.ninputs))

    samples, scores = [0], [lqrl.score(problem, act)]

    class Scorer(BaseCallback):  # type: ignore[misc]
        def _on_step(self) -> bool:
            if self.num_timesteps % every == 0:
                samples.append(self.num_timesteps)
                scores.append(lqrl.score(problem, act))
                print(f"{agent}: {self.num_timesteps} steps, score {scores[-1]:.2f}",
                      flush=True)
            return True

    model.learn(total_timesteps=steps, callback=Scorer())
    env.close()
    return np.array(samples), np.array(scores)


def lqrl_curve(algorithm: str, steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """lqrl's learning curve over the same number of samples (snapshots every 5 s)."""
    problem = lqrl.dc_motor_problem()
    config = lqrl.TrainConfig(algorithm=algorithm, duration=steps * problem.dt, seed=seed)
    result = lqrl.run_experiment(config, problem)
    return np.round(np.asarray(result.times) / problem.dt), np.asarray(result.scores)


def plot(curves: dict[str, tuple[np.ndarray, np.ndarray]], references: dict[str, float],
         path: Path) -> None:
    """Scores against samples, one line per learner, references dashed."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.subplots()
    for name, (x, y) in curves.items():
        ax.plot(x, y, marker=".", label=name)
    for (name, value), style in zip(references.items(), ("--", ":")):
        ax.axhline(value, color="gray", linestyle=style, label=name)
    ax.set_xlabel("samples (steps of 5 ms)")
    ax.set_ylabel("score (mean discounted return)")
    low = min(min(float(np.min(y)) for _, y in curves.values()), *references.values())
    ax.set_ylim(low - 0.05 * abs(low), -200)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    fig.savefig(path, dpi=150)


def main(argv: list[str] | None = None) -> int:
    """Run the comparison and write ``curves.json`` and ``deep_rl.png`` into ``--out``."""
    args = parse_args(argv)
    require_sb3()
    args.out.mkdir(parents=True, exist_ok=True)
    problem = lqrl.dc_motor_problem()
    design = lqrl.discounted_lqr(problem)
    references = {
        "saturated LQR": lqrl.score(problem, lambda x: problem.saturate_input(
            x @ np.atleast_2d(design.L).T)),
        "u = 0": lqrl.score(problem, lambda x: np.zeros((len(x), problem.ninputs))),
    }
    curves = {"online LSPI, monotone": lqrl_curve("monotone", args.steps, args.seed),
              "online LSPI": lqrl_curve("online", args.steps, args.seed)}
    for agent in [a.strip() for a in args.agents.split(",") if a.strip()]:
        if agent not in ("sac", "dqn"):
            raise lqrl.InvalidParameterError(f"agents: expected sac or dqn, got {agent!r}")
        curves[agent.upper()] = deep_rl_curve(agent, args.steps, args.eval_every, args.seed)
    (args.out / "curves.json").write_text(json.dumps(
        {k: {"samples": x.tolist(), "scores": y.tolist()} for k, (x, y) in curves.items()}
        | {"references": references}, indent=2) + "\n")
    plot(curves, references, args.out / "deep_rl.png")
    print(f"wrote {args.out / 'curves.json'} and {args.out / 'deep_rl.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
