"""
The harness's Ray backend next to its local backend: the same small sweep, run by each, idle and under load.

Each backend trains the same runs (fresh output folders, same commands), one process at a time with one thread, and
the script prints each run's training wall clock (``wall_clock_s`` of ``results.csv``: the training process alone) and
each sweep's total (Ray's start-up included). ``--load K`` keeps K busy processes (pure-Python loops at this process's
priority) running during both sweeps, to show how each backend shares a contended machine.
``--ray-worker-niceness 15`` starts the local Ray with Ray's own default niceness for its workers (the harness uses 0).

    python benchmarks/ray_overhead.py                 # idle machine
    python benchmarks/ray_overhead.py --load 2        # two busy processes beside the sweep
    python benchmarks/ray_overhead.py --load 2 --ray-worker-niceness 15
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from sb3_bdqn.zoo import benchmark


def spin() -> None:
    """Burn one core until terminated."""
    while True:
        pass


def sweep(out: Path, backend: str, args: argparse.Namespace) -> tuple[float, pd.DataFrame]:
    """:return: the sweep's total wall clock and its ``results.csv``"""
    argv = [
        *("--algos", *args.algos, "--envs", args.env, "--seeds", *map(str, args.seeds)),
        *("-n", str(args.n_timesteps), "--eval-episodes", "2", "--bootstrap-reps", "10", "--out", str(out)),
        *("--backend", backend),
    ]
    start = time.perf_counter()
    status = benchmark.main(argv)
    total = time.perf_counter() - start
    if status != 0:
        raise SystemExit(f"the {backend} sweep failed (see {out})")
    return total, pd.read_csv(out / "results.csv")


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=["dqn"])
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    parser.add_argument("-n", "--n-timesteps", type=int, default=3000)
    parser.add_argument("--load", type=int, default=0, help="busy processes running beside both sweeps")
    parser.add_argument("--ray-worker-niceness", type=int, default=None, help="niceness of the local Ray's workers")
    args = parser.parse_args(argv)
    if args.load < 0:
        parser.error(f"--load must be >= 0, got {args.load}")
    if args.ray_worker_niceness is not None:
        os.environ["RAY_worker_niceness"] = str(args.ray_worker_niceness)  # kept by the harness

    busy = [multiprocessing.Process(target=spin, daemon=True) for _ in range(args.load)]
    for process in busy:
        process.start()
    try:
        with tempfile.TemporaryDirectory() as folder:
            results = {backend: sweep(Path(folder) / backend, backend, args) for backend in ("local", "ray")}
    finally:
        for process in busy:
            process.terminate()

    (local_total, local_rows), (ray_total, ray_rows) = results["local"], results["ray"]
    niceness = "harness default" if args.ray_worker_niceness is None else args.ray_worker_niceness
    print(
        f"{len(local_rows)} runs ({', '.join(args.algos)} on {args.env}, {args.n_timesteps} steps), "
        f"{args.load} busy processes, Ray worker niceness: {niceness}"
    )
    print(f"{'run':<28} {'local s':>9} {'ray s':>9} {'ray/local':>10}")
    for (_, local_row), (_, ray_row) in zip(local_rows.iterrows(), ray_rows.iterrows(), strict=True):
        name = f"{local_row['algo']} seed {local_row['seed']}"
        ratio = ray_row["wall_clock_s"] / local_row["wall_clock_s"]
        print(f"{name:<28} {local_row['wall_clock_s']:>9.1f} {ray_row['wall_clock_s']:>9.1f} {ratio:>10.2f}")
    local_train, ray_train = local_rows["wall_clock_s"].sum(), ray_rows["wall_clock_s"].sum()
    print(f"{'training, all runs':<28} {local_train:>9.1f} {ray_train:>9.1f} {ray_train / local_train:>10.2f}")
    print(f"{'sweep total':<28} {local_total:>9.1f} {ray_total:>9.1f} {ray_total / local_total:>10.2f}")
    print(
        f"fixed cost of the Ray sweep beyond its training time: {(ray_total - ray_train) - (local_total - local_train):.1f} s"
    )


if __name__ == "__main__":
    main()
