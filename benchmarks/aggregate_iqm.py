"""
IQM across environments of a benchmark sweep's final evaluations (``python -m sb3_bdqn.zoo.benchmark --out DIR``), as
rliable aggregates Atari games: each environment's scores min-max normalised over all runs of that environment,
then the IQM over every (seed, environment) score of an algorithm, with a 95% stratified-bootstrap CI.

    python benchmarks/aggregate_iqm.py --out benchmarks/results/minatar_control \
        --envs MinAtar/Breakout-v1 MinAtar/SpaceInvaders-v1 MinAtar/Asterix-v1

``--last-evaluations K`` scores each run by the mean of its last K evaluations (K x the evaluation episodes, read
from the run's ``evaluations.npz``) instead of the final one: a check of how much a ranking owes to the noise of a
single evaluation. ``--per-env`` also prints each environment's raw IQM over seeds. Several ``--out`` folders are
read in order; a run (algo, env, seed) in a later folder replaces the same run in an earlier one.
"""

import argparse
import csv
from pathlib import Path

import numpy as np
from scipy import stats

from sb3_bdqn.zoo.benchmark import iqm_with_ci, load_evaluations


def run_folder(out: Path, row: dict[str, str]) -> Path:
    """The run's zoo folder: ``run_dir`` as the harness wrote it, else the same folder under ``out/logs`` (moved)."""
    run_dir = Path(row["run_dir"])
    return run_dir if run_dir.is_dir() else out / "logs" / row["algo"] / run_dir.name


def score(out: Path, row: dict[str, str], last: int) -> float | None:
    """The final evaluation, or the mean of the last ``last`` evaluations (None where they are not on disk)."""
    if last == 1:
        return float(row["final_eval_mean"])
    _, returns = load_evaluations(run_folder(out, row))
    return float(returns[-last:].mean()) if len(returns) >= last else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, nargs="+", required=True, help="the sweeps' --out folders (their results.csv)")
    parser.add_argument("--envs", nargs="+", required=True, help="env labels as in results.csv")
    parser.add_argument("--algos", nargs="+", default=None, help="algorithms to include (default: all in the csv)")
    parser.add_argument("--last-evaluations", type=int, default=1, help="score = mean of the last K evaluations")
    parser.add_argument("--per-env", action="store_true", help="also print each environment's IQM over seeds")
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
    args = parser.parse_args()
    if args.last_evaluations < 1:
        raise SystemExit(f"--last-evaluations must be >= 1, got {args.last_evaluations}")
    final: dict[tuple[str, str, int], float] = {}
    unscored: dict[tuple[str, str, int], Path] = {}  # runs whose evaluations are not on disk
    for out in args.out:
        with open(out / "results.csv") as file:
            for row in csv.DictReader(file):
                if row["env"] not in args.envs or (args.algos and row["algo"] not in args.algos):
                    continue
                key = (row["algo"], row["env"], int(row["seed"]))
                value = score(out, row, args.last_evaluations)
                if value is None:
                    unscored[key] = run_folder(out, row)
                else:
                    final[key] = value
                    unscored.pop(key, None)
    if unscored:
        lacking = ", ".join(f"{key} in {folder}" for key, folder in unscored.items())
        raise SystemExit(f"--last-evaluations {args.last_evaluations}: runs with fewer evaluations on disk: {lacking}")
    algos = sorted({algo for algo, _, _ in final})
    seeds = sorted({seed for _, _, seed in final})
    missing = [(a, e, s) for a in algos for e in args.envs for s in seeds if (a, e, s) not in final]
    if missing:
        raise SystemExit(f"--envs: runs missing from {[str(out / 'results.csv') for out in args.out]}: {missing}")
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
    what = "final evaluations" if args.last_evaluations == 1 else f"means of the last {args.last_evaluations} evaluations"
    print(f"IQM of min-max normalised {what} over {len(seeds)} seeds x {len(args.envs)} envs, 95% CI:")
    for algo, (iqm, low_ci, high_ci) in estimates.items():
        print(f"  {algo:6s} {iqm:.3f} [{low_ci:.3f}, {high_ci:.3f}]")
    if args.per_env:
        print(f"Per environment, IQM over seeds of the {what} (per seed):")
        for env in args.envs:
            for algo in algos:
                values = [final[algo, env, seed] for seed in seeds]
                iqm = stats.trim_mean(values, proportiontocut=0.25)
                print(f"  {env} {algo:6s} {iqm:.3g} ({', '.join(f'{value:.3g}' for value in values)})")


if __name__ == "__main__":
    main()
