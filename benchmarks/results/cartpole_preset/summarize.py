"""
Per-seed table of the CartPole-v1 preset sweep (benchmarks/results/cartpole_preset/sweep.sh).

Reads ``logs/cartpole_preset/<algo>-<config>/seed_<S>/``: ``<algo>/CartPole-v1_1/evaluations.npz`` (the zoo's
EvalCallback; the last row is the final evaluation), ``0.monitor.csv`` (training episodes), ``tb/`` (SB3's
tensorboard scalars: ``posterior/prior_share`` and ``posterior/predictive_std``, averaged over the last 10% of
the budget; SB3 writes them at the EvalCallback's dumps only) and ``wall_s.txt``.

Usage: python benchmarks/results/cartpole_preset/summarize.py [RUN_FOLDER ...] [--csv OUT.csv] [--saved-episodes K]
(default: every folder under logs/cartpole_preset/). Solved = final evaluation mean >= 475. With
``--saved-episodes K`` the saved final model is also evaluated (K episodes, eval env seeded with the run's seed;
run with ``PYTHONPATH=<code the runs used>`` so that the models load with their own code).
"""

from __future__ import annotations

import argparse
import csv
import glob
from pathlib import Path

import numpy as np

SOLVED = 475.0
#: number of last training episodes averaged in the "training return" column
N_LAST = 20


def late_scalar(tb_folder: Path, tag: str, budget: int) -> float:
    """Mean of a tensorboard scalar over the last 10% of the budget (nan when absent)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    values: list[float] = []
    for events in sorted(tb_folder.glob("**/events.out.tfevents.*")):
        accumulator = EventAccumulator(str(events), size_guidance={"scalars": 0})
        accumulator.Reload()
        if tag in accumulator.Tags()["scalars"]:
            values += [event.value for event in accumulator.Scalars(tag) if event.step > 0.9 * budget]
    return float(np.mean(values)) if values else float("nan")


def saved_model_return(run_dir: Path, algo: str, seed: int, episodes: int) -> float:
    """
    Deterministic return of the saved final model (for BDQN: after the posterior refresh that the last step
    triggers, which runs after the last EvalCallback evaluation) on an evaluation env seeded with ``seed``.
    """
    from stable_baselines3 import DQN
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_bdqn import BDQN

    model = (BDQN if algo == "bdqn" else DQN).load(run_dir / "CartPole-v1.zip", device="cpu")
    env = make_vec_env("CartPole-v1", n_envs=1, seed=seed)
    returns, _ = evaluate_policy(model, env, n_eval_episodes=episodes, deterministic=True, return_episode_rewards=True)
    return float(np.mean(returns))


def read_seed(folder: Path, saved_episodes: int = 0) -> dict | None:
    matches = sorted(folder.glob("*/CartPole-v1_*/evaluations.npz"))
    wall_file = folder / "wall_s.txt"
    if not matches or not wall_file.is_file():
        return None
    run_dir = matches[-1].parent
    data = np.load(matches[-1])
    results = data["results"]
    budget = int(data["timesteps"][-1])
    monitor = run_dir / "0.monitor.csv"
    returns = np.array([float(line.split(",")[0]) for line in monitor.read_text().splitlines()[2:]])
    seed = int(folder.name.removeprefix("seed_"))
    algo = run_dir.parent.name
    saved = saved_model_return(run_dir, algo, seed, saved_episodes) if saved_episodes else float("nan")
    return {
        "run": folder.parent.name,
        "seed": seed,
        "budget": budget,
        "final": float(results[-1].mean()),
        "final_std": float(results[-1].std()),
        "curve": " ".join(f"{r.mean():.0f}" for r in results),
        "train_return": float(returns[-N_LAST:].mean()) if returns.size else float("nan"),
        "prior_share": late_scalar(folder / "tb", "posterior/prior_share", budget),
        "predictive_std": late_scalar(folder / "tb", "posterior/predictive_std", budget),
        "saved_model": saved,
        "wall_s": float(wall_file.read_text()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folders", nargs="*")
    parser.add_argument("--csv", default=None)
    parser.add_argument(
        "--saved-episodes", type=int, default=0, help="also evaluate the saved final model over this many episodes"
    )
    args = parser.parse_args()
    folders = [Path(f) for f in args.folders] or [Path(f) for f in sorted(glob.glob("logs/cartpole_preset/*"))]
    rows = []
    for folder in folders:
        seeds = sorted(folder.glob("seed_*"), key=lambda p: int(p.name.removeprefix("seed_")))
        runs = [row for row in (read_seed(seed, args.saved_episodes) for seed in seeds) if row is not None]
        if not runs:
            continue
        rows += runs
        finals = np.array([run["final"] for run in runs])
        print(
            f"\n{folder.name}: solved {int((finals >= SOLVED).sum())}/{len(runs)}, "
            f"final {finals.mean():.1f} +/- {finals.std():.1f}, wall {np.mean([r['wall_s'] for r in runs]):.0f} s"
        )
        print(
            "| seed | final eval | eval curve (every N/10) | saved model | training return (last 20) | prior_share "
            "| predictive_std |"
        )
        print("|---|---|---|---|---|---|---|")
        for run in runs:
            print(
                f"| {run['seed']} | {run['final']:.1f} ± {run['final_std']:.1f} | {run['curve']} | {run['saved_model']:.1f} | "
                f"{run['train_return']:.1f} | {run['prior_share']:.4f} | {run['predictive_std']:.3f} |"
            )
    if args.csv and rows:
        with open(args.csv, "w", newline="") as file:
            writer = csv.DictWriter(file, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)


if __name__ == "__main__":
    main()
