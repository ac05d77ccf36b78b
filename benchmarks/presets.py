"""
Build the preset tables of docs/results/minatar_control.md from rl-zoo logs.

Reads every run under ``LOG_FOLDER/<algo>/<env>_<id>/`` written by ``train.py`` (see benchmarks/run_presets.sh):
``evaluations.npz`` (EvalCallback: the last evaluation is the final one), ``<env>/args.yml`` (seed, budget),
``0.monitor.csv`` (start time) and the final model ``<env>.zip`` (its modification time ends the run).

Usage: python benchmarks/presets.py [LOG_FOLDER] [--algos bdqn dqn] [--envs CartPole-v1 ...] [--at STEPS]
"""

from __future__ import annotations

import argparse
import glob
import json
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import yaml

#: number of last training episodes averaged in the "training return" column
N_LAST = 20


def read_run(run_dir: Path, train_windows: Sequence[tuple[int, int]] = ()) -> dict | None:
    evaluations = run_dir / "evaluations.npz"
    if not evaluations.is_file():
        return None
    # the zoo's <ENV>/args.yml (the folder name is <ENV>_<id> for the zoo, <TAG>_<id> for the harness: env kwargs)
    args_files = sorted(run_dir.glob("*/args.yml"))
    if not args_files:
        return None
    args_file = args_files[0]
    model_file = run_dir / f"{args_file.parent.name}.zip"
    if not model_file.is_file():
        return None  # unfinished run
    with open(args_file) as file:
        args = yaml.load(file, Loader=yaml.UnsafeLoader)
    data = np.load(evaluations)
    results = data["results"]
    monitor = run_dir / "0.monitor.csv"
    wall_clock = float("nan")
    train_return = float("nan")
    window_returns = [float("nan")] * len(train_windows)
    if monitor.is_file():
        lines = monitor.read_text().splitlines()
        t_start = json.loads(lines[0].lstrip("#"))["t_start"]
        wall_clock = model_file.stat().st_mtime - t_start
        # training episodes (behaviour policy: Thompson for BDQN, epsilon-greedy for DQN): mean of the last N_LAST
        returns = np.array([float(line.split(",")[0]) for line in lines[2:]])
        ends = np.cumsum([int(line.split(",")[1]) for line in lines[2:]])  # env step at each episode's end
        if returns.size:
            train_return = float(np.mean(returns[-N_LAST:]))
        for index, (low, high) in enumerate(train_windows):
            inside = (ends > low) & (ends <= high)
            if inside.any():
                window_returns[index] = float(returns[inside].mean())
    return {
        "algo": args["algo"],
        "env": args["env"],
        "seed": args["seed"],
        "budget": int(data["timesteps"][-1]),
        "final": float(results[-1].mean()),
        "n_episodes": int(results.shape[1]),
        "curve": [float(r.mean()) for r in results],
        "eval_steps": [int(step) for step in data["timesteps"]],
        "wall_clock": wall_clock,
        "train_return": train_return,
        "window_returns": window_returns,
        "path": str(run_dir),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("log_folder", nargs="?", default="logs/presets")
    parser.add_argument("--algos", nargs="+", default=None)
    parser.add_argument("--envs", nargs="+", default=None)
    parser.add_argument("--runs", action="store_true", help="also list every run")
    parser.add_argument("--at", type=int, default=None, help="also report the evaluation at this step")
    parser.add_argument(
        "--train-window",
        nargs=2,
        type=int,
        action="append",
        default=[],
        metavar=("LOW", "HIGH"),
        help="with --runs: also the mean training return of the episodes ending in (LOW, HIGH] steps (repeatable)",
    )
    args = parser.parse_args()

    groups: dict[tuple[str, int, str], list[dict]] = defaultdict(list)
    # zoo run folders (<algo>/<env>_<id>/, as in the harness's OUT/logs), also nested deeper (older harness layout)
    # (glob.glob follows symbolic links to run folders, Path.rglob does not)
    for run_dir in sorted({Path(path).parent for path in glob.glob(f"{args.log_folder}/**/evaluations.npz", recursive=True)}):
        run = read_run(run_dir, [tuple(window) for window in args.train_window])
        if run is None:
            continue
        if (args.algos and run["algo"] not in args.algos) or (args.envs and run["env"] not in args.envs):
            continue
        groups[(run["env"], run["budget"], run["algo"])].append(run)

    at_header = f" eval at {args.at:.0e} steps, mean ± std |" if args.at else ""
    print(
        "| env | budget (steps) | algo | seeds | final eval return, mean ± std over seeds | per-seed final | "
        f"eval curve (mean over seeds) |{at_header} training return, last 20 episodes | wall-clock per run (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|" + ("---|" if args.at else ""))
    for (env, budget, algo), runs in sorted(groups.items()):
        runs.sort(key=lambda r: r["seed"])
        finals = np.array([r["final"] for r in runs])
        curve = np.mean([r["curve"] for r in runs], axis=0) if len({len(r["curve"]) for r in runs}) == 1 else []
        walls = np.array([r["wall_clock"] for r in runs])
        trains = np.array([r["train_return"] for r in runs])
        at_cell = ""
        if args.at:
            at = np.array([r["curve"][r["eval_steps"].index(args.at)] if args.at in r["eval_steps"] else np.nan for r in runs])
            at_cell = f" {np.nanmean(at):.1f} ± {np.nanstd(at):.1f} |"
        print(
            f"| {env} | {budget:.0e} | {algo} | {len(runs)} | {finals.mean():.1f} ± {finals.std():.1f} | "
            f"{', '.join(f'{f:.1f}' for f in finals)} | {' → '.join(f'{c:.0f}' for c in curve)} |{at_cell} "
            f"{np.nanmean(trains):.1f} ± {np.nanstd(trains):.1f} | {np.nanmean(walls):.0f} ± {np.nanstd(walls):.0f} |"
        )
    if args.runs:
        print()
        for runs in groups.values():
            for run in runs:
                windows = "".join(
                    f", training return in ({low:g}, {high:g}] {value:.1f}"
                    for (low, high), value in zip(args.train_window, run["window_returns"], strict=True)
                )
                print(f"{run['path']}: seed {run['seed']} final {run['final']:.1f} wall {run['wall_clock']:.0f} s{windows}")


if __name__ == "__main__":
    main()
