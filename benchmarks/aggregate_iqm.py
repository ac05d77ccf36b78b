"""
IQM across environments of a benchmark sweep's final evaluations (``python -m sb3_bdqn.zoo.benchmark --out DIR``), as
rliable aggregates Atari games: each environment's scores min-max normalised over all runs of that environment,
then the IQM over every (seed, environment) score of an algorithm, with a 95% stratified-bootstrap CI.

    python benchmarks/aggregate_iqm.py --out benchmarks/results/minatar_control \
        --envs MinAtar/Breakout-v1 MinAtar/SpaceInvaders-v1 MinAtar/Asterix-v1
"""

import argparse
import csv
from pathlib import Path

import numpy as np

from sb3_bdqn.zoo.benchmark import iqm_with_ci


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="the sweep's --out folder (its results.csv)")
    parser.add_argument("--envs", nargs="+", required=True, help="env labels as in results.csv")
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
    args = parser.parse_args()
    with open(args.out / "results.csv") as file:
        rows = [row for row in csv.DictReader(file) if row["env"] in args.envs]
    final = {(row["algo"], row["env"], int(row["seed"])): float(row["final_eval_mean"]) for row in rows}
    algos = sorted({algo for algo, _, _ in final})
    seeds = sorted({seed for _, _, seed in final})
    missing = [(a, e, s) for a in algos for e in args.envs for s in seeds if (a, e, s) not in final]
    if missing:
        raise SystemExit(f"--envs: runs missing from {args.out / 'results.csv'}: {missing}")
    low = {env: min(v for (_, e, _), v in final.items() if e == env) for env in args.envs}
    high = {env: max(v for (_, e, _), v in final.items() if e == env) for env in args.envs}
    constant = [env for env in args.envs if high[env] == low[env]]
    if constant:
        raise SystemExit(f"--envs: every run scored the same on {constant}: min-max normalisation needs a range")
    scores = {
        algo: np.array([[(final[algo, env, seed] - low[env]) / (high[env] - low[env]) for env in args.envs] for seed in seeds])
        for algo in algos
    }
    estimates = iqm_with_ci(scores, args.reps)  # the harness's own (seeded, so reruns print the same CIs)
    print(f"IQM of min-max normalised final evaluations over {len(seeds)} seeds x {len(args.envs)} envs, 95% CI:")
    for algo, (iqm, low_ci, high_ci) in estimates.items():
        print(f"  {algo:6s} {iqm:.3f} [{low_ci:.3f}, {high_ci:.3f}]")


if __name__ == "__main__":
    main()
