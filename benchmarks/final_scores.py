"""
Final evaluation returns of a sweep, per environment and algorithm: one panel per environment, the IQM over seeds as a
thick line and each seed's final evaluation as a dot. Reads the harness's ``results.csv`` (``python -m sb3_bdqn.zoo.benchmark
... --out OUT``); the figure of the documentation's MinAtar and control results::

    python benchmarks/final_scores.py benchmarks/results/minatar_control --algos su bdqn dqn \\
        --envs MinAtar/Breakout-v1 MinAtar/SpaceInvaders-v1 MinAtar/Asterix-v1 MinAtar/Freeway-v1 MinAtar/Seaquest-v1 \\
        CartPole-v1 Acrobot-v1 --png docs/img/final_scores_minatar_control.png
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats


def iqm(values: Sequence[float]) -> float:
    """Interquartile mean (25% trimmed mean), the statistic of the harness's ``summary.md``."""
    return float(stats.trim_mean(np.asarray(values, dtype=float), proportiontocut=0.25))


def plot(results: pd.DataFrame, algos: Sequence[str], envs: Sequence[str], png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(envs), figsize=(2.6 * len(envs), 3.0), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, env in zip(axes[0], envs, strict=True):
        for i, algo in enumerate(algos):
            finals = results[(results["env"] == env) & (results["algo"] == algo)]["final_eval_mean"].to_numpy()
            if len(finals) == 0:
                continue
            ax.hlines(iqm(finals), i - 0.3, i + 0.3, color=colors[i % len(colors)], linewidth=3)
            ax.scatter(np.full(len(finals), i), finals, color=colors[i % len(colors)], s=14, zorder=3)
        ax.set_xticks(range(len(algos)), list(algos))
        ax.set_xlim(-0.6, len(algos) - 0.4)
        ax.set_title(env.removeprefix("MinAtar/"), fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel("final evaluation return\n(line: IQM; dots: seeds)")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", type=Path, help="harness output folder (holds results.csv)")
    parser.add_argument("--algos", nargs="+", default=None, help="algorithms in plotting order (default: as in the csv)")
    parser.add_argument("--envs", nargs="+", default=None, help="environments in panel order (default: as in the csv)")
    parser.add_argument("--png", type=Path, required=True, help="figure to write")
    args = parser.parse_args(argv)
    results = pd.read_csv(args.out / "results.csv")
    results = results[results["status"].astype(str).str.startswith("done")]  # "done" or "done (skipped)"
    algos = args.algos or list(dict.fromkeys(results["algo"]))
    unknown = sorted(set(algos) - set(results["algo"]))
    if unknown:
        raise SystemExit(f"--algos: {unknown} not in {args.out / 'results.csv'} (has {sorted(set(results['algo']))})")
    envs = args.envs or list(dict.fromkeys(results["env"]))
    unknown = sorted(set(envs) - set(results["env"]))
    if unknown:
        raise SystemExit(f"--envs: {unknown} not in {args.out / 'results.csv'} (has {sorted(set(results['env']))})")
    plot(results, algos, envs, args.png)
    for env in envs:
        row = [
            f"{algo} {iqm(results[(results['env'] == env) & (results['algo'] == algo)]['final_eval_mean']):.3g}"
            for algo in algos
        ]
        print(f"{env}: " + ", ".join(row))


if __name__ == "__main__":
    main()
