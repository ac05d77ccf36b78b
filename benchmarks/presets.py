"""
Build the preset table of docs/presets.md from rl-zoo logs.

Reads every run under ``LOG_FOLDER/<algo>/<env>_<id>/`` written by ``train.py`` (see benchmarks/run_presets.sh):
``evaluations.npz`` (EvalCallback: the last evaluation is the final one), ``<env>/args.yml`` (seed, budget),
``0.monitor.csv`` (start time) and the final model ``<env>.zip`` (its modification time ends the run).

Usage: python benchmarks/presets.py [LOG_FOLDER] [--algos bdqn dqn] [--envs CartPole-v1 ...]
"""

from __future__ import annotations

import argparse
import json
import re
from collections import defaultdict
from pathlib import Path

import numpy as np
import yaml

#: number of last training episodes averaged in the "training return" column
N_LAST = 20


def read_run(run_dir: Path) -> dict | None:
    evaluations = run_dir / "evaluations.npz"
    if not evaluations.is_file():
        return None
    env_folder = re.sub(r"_\d+$", "", run_dir.name)
    args_file = run_dir / env_folder / "args.yml"
    model_file = run_dir / f"{env_folder}.zip"
    if not args_file.is_file() or not model_file.is_file():
        return None  # unfinished run
    with open(args_file) as file:
        args = yaml.load(file, Loader=yaml.UnsafeLoader)
    data = np.load(evaluations)
    results = data["results"]
    monitor = run_dir / "0.monitor.csv"
    wall_clock = float("nan")
    train_return = float("nan")
    if monitor.is_file():
        lines = monitor.read_text().splitlines()
        t_start = json.loads(lines[0].lstrip("#"))["t_start"]
        wall_clock = model_file.stat().st_mtime - t_start
        # training episodes (behaviour policy: Thompson for BDQN, epsilon-greedy for DQN): mean of the last N_LAST
        returns = [float(line.split(",")[0]) for line in lines[2:]]
        if returns:
            train_return = float(np.mean(returns[-N_LAST:]))
    return {
        "algo": args["algo"],
        "env": args["env"],
        "seed": args["seed"],
        "budget": int(data["timesteps"][-1]),
        "final": float(results[-1].mean()),
        "n_episodes": int(results.shape[1]),
        "curve": [float(r.mean()) for r in results],
        "wall_clock": wall_clock,
        "train_return": train_return,
        "path": str(run_dir),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("log_folder", nargs="?", default="logs/presets")
    parser.add_argument("--algos", nargs="+", default=None)
    parser.add_argument("--envs", nargs="+", default=None)
    parser.add_argument("--runs", action="store_true", help="also list every run")
    args = parser.parse_args()

    groups: dict[tuple[str, int, str], list[dict]] = defaultdict(list)
    for run_dir in sorted(Path(args.log_folder).glob("*/*_*")):
        run = read_run(run_dir)
        if run is None:
            continue
        if (args.algos and run["algo"] not in args.algos) or (args.envs and run["env"] not in args.envs):
            continue
        groups[(run["env"], run["budget"], run["algo"])].append(run)

    print(
        "| env | budget (steps) | algo | seeds | final eval return, mean ± std over seeds | per-seed final | "
        "eval curve (mean over seeds) | training return, last 20 episodes | wall-clock per run (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for (env, budget, algo), runs in sorted(groups.items()):
        runs.sort(key=lambda r: r["seed"])
        finals = np.array([r["final"] for r in runs])
        curve = np.mean([r["curve"] for r in runs], axis=0) if len({len(r["curve"]) for r in runs}) == 1 else []
        walls = np.array([r["wall_clock"] for r in runs])
        trains = np.array([r["train_return"] for r in runs])
        print(
            f"| {env} | {budget:.0e} | {algo} | {len(runs)} | {finals.mean():.1f} ± {finals.std():.1f} | "
            f"{', '.join(f'{f:.1f}' for f in finals)} | {' → '.join(f'{c:.0f}' for c in curve)} | "
            f"{np.nanmean(trains):.1f} ± {np.nanstd(trains):.1f} | {np.nanmean(walls):.0f} ± {np.nanstd(walls):.0f} |"
        )
    if args.runs:
        print()
        for runs in groups.values():
            for run in runs:
                print(f"{run['path']}: seed {run['seed']} final {run['final']:.1f} wall {run['wall_clock']:.0f} s")


if __name__ == "__main__":
    main()
