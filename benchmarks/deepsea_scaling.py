"""
DeepSea scaling report: bsuite's score and episodes to solve against N, from the comparison harness's output.

Reads ``results.csv`` of one or more harness folders (``python -m sb3_bdqn.zoo.benchmark ... --out OUT``; without one,
e.g. while the sweep runs, the finished runs' ``result.json`` markers) and the
Monitor log (``0.monitor.csv``: ``bad_episode`` and, when recorded, ``diagonal_depth``) of each finished DeepSea run,
and prints per algorithm (``algo``, or ``algo (folder)`` when several folders are given):

* bsuite's score at threshold 0.9 (bsuite's) and 0.8 (its former default): a size counts for a seed when the run is
  solved (running bad-episode fraction < threshold) before ``2^N + 100`` episodes and within the run's budget
  (episodes <= min(budget / N, 10,000), bsuite's ``num_episodes``); the score of a seed is the fraction of the
  sweep's sizes (``--sizes``, default bsuite's 21: 10, 12, ..., 50) that count, sizes not run counting as failures;
  the table gives the mean over seeds and how many sizes were run. Solve times are bsuite's own (first episode that
  bsuite's logger writes, 1..10, 12, 14, 17, 20, 25, ..., with the fraction below the threshold); ``--every-episode``
  uses the first episode instead (never later).
* per N: episodes to solve at 0.9 (median over seeds, unsolved = infinitely late; and per seed), the mean depth on
  the diagonal per episode (over all episodes, and over the episodes before the 0.9 solve: uniform random play
  gives 1 - 2^-N), and the wall-clock per run.

``--png`` draws episodes to solve at 0.9 against N on log-log axes (per-seed points, the median per N; unsolved runs
as open triangles at their last episode) with the reference lines 10^-0.95 N^2.5 (Successor Uncertainties' fitted
scaling, SU paper code ``plot_scaling.py``), 10^-0.5 N^3 (Bootstrapped DQN + prior, as quoted there from Osband et
al. 2018) and bsuite's dithering limit 2^N + 100; a second panel shows the mean diagonal depth before solving.

Example::

    python benchmarks/deepsea_scaling.py benchmarks/results/deepsea_su --png docs/img/deepsea_su_scaling.png \\
        --text benchmarks/results/deepsea_su/scaling.md
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from sb3_bdqn.envs.deep_sea_scoring import (
    BSUITE_FORGIVENESS,
    BSUITE_NUM_EPISODES,
    BSUITE_SIZES,
    episodes_to_solve,
)

THRESHOLDS = (0.9, 0.8)
#: Reference lines: (label, coefficient, exponent)
REFERENCES = (
    ("SU paper fit $10^{-0.95} N^{2.5}$", 10**-0.95, 2.5),
    ("BootDQN+prior $10^{-0.5} N^3$", 10**-0.5, 3.0),
)


@dataclass
class Run:
    """One finished DeepSea run."""

    algo: str
    size: int
    seed: int
    budget_episodes: int
    episodes: int
    wall_clock_s: float
    solved_at: dict[float, int | None] = field(default_factory=dict)
    mean_depth: float = math.nan
    mean_depth_before_solved: float = math.nan

    def counts(self, threshold: float) -> bool:
        """Whether the run counts for bsuite's score at ``threshold`` (solved before 2^N + 100 and in the budget)."""
        solved = self.solved_at.get(threshold)
        return solved is not None and solved <= self.budget_episodes and solved < 2**self.size + BSUITE_FORGIVENESS


def read_monitor(path: Path) -> pd.DataFrame:
    """:return: the Monitor CSV (one row per episode), without its JSON header line"""
    return pd.read_csv(path, skiprows=1)


def load_runs(folders: Sequence[Path], every_episode: bool = False) -> list[Run]:
    """
    :param folders: harness output folders (each with ``results.csv``) or ``results.csv`` files
    :param every_episode: solve time = first episode below the threshold (default: first episode bsuite logs)
    :return: the finished DeepSea runs, labelled ``algo`` or ``algo (folder)`` when several folders are read
    """
    runs: list[Run] = []
    csv_paths = [folder if folder.suffix == ".csv" else folder / "results.csv" for folder in folders]
    for csv_path in csv_paths:
        out = csv_path.parent
        table = pd.read_csv(csv_path) if csv_path.is_file() else rows_from_markers(out)
        for _, row in table.iterrows():
            if not str(row.get("status", "")).startswith("done") or row["env_id"] != "DeepSea-v0":
                continue
            kwargs = json.loads(row["env_kwargs"]) if isinstance(row["env_kwargs"], str) else {}
            size = int(kwargs.get("size", 10))
            seed = int(row["seed"])
            monitor_path = _monitor_path(out, str(row["algo"]), str(row.get("run_dir", "")), size, seed)
            monitor = read_monitor(monitor_path)
            bad = monitor["bad_episode"].to_numpy()
            budget_episodes = min(int(row["budget"]) // size, BSUITE_NUM_EPISODES)
            label = str(row["algo"]) if len(csv_paths) == 1 else f"{row['algo']} ({out.name})"
            run = Run(label, size, seed, budget_episodes, len(bad), float(row.get("wall_clock_s", math.nan)))
            for threshold in THRESHOLDS:
                run.solved_at[threshold] = episodes_to_solve(
                    bad, threshold=threshold, num_episodes=budget_episodes, logged_only=not every_episode
                )
            if "diagonal_depth" in monitor:
                depth = monitor["diagonal_depth"].to_numpy(dtype=np.float64)
                run.mean_depth = float(depth.mean())
                solved = run.solved_at[0.9]
                before = depth[: solved - 1] if solved is not None else depth
                run.mean_depth_before_solved = float(before.mean()) if before.size else math.nan
            runs.append(run)
    return runs


def rows_from_markers(out: Path) -> pd.DataFrame:
    """
    ``results.csv``'s columns used here, from the finished runs' ``result.json`` markers (a sweep still running has
    no ``results.csv`` yet: the harness writes it at the end, or with ``--analyze-only``).

    :param out: harness output folder
    :return: one row per finished DeepSea run in ``out/logs/<algo>/DeepSea-v0_size<N>_<K>/``
    """
    rows = []
    for marker in sorted(out.glob("logs/*/DeepSea-v0_size*_*/result.json")):
        run_dir = marker.parent
        size_text, _, k_text = run_dir.name.removeprefix("DeepSea-v0_size").partition("_")
        if not (size_text.isdigit() and k_text.isdigit()):
            continue  # other env kwargs than size
        content = json.loads(marker.read_text())
        command = [str(item) for item in content.get("command", [])]
        size = int(size_text)
        budget = int(command[command.index("-n") + 1]) if "-n" in command else BSUITE_NUM_EPISODES * size
        rows.append(
            dict(algo=run_dir.parent.name, env_id="DeepSea-v0", env_kwargs=json.dumps({"size": size}))
            | dict(seed=int(k_text) - 1, budget=budget, wall_clock_s=content.get("wall_clock_s", math.nan))
            | dict(status="done", run_dir=str(run_dir))
        )
    columns = ["algo", "env_id", "env_kwargs", "seed", "budget", "wall_clock_s", "status", "run_dir"]
    return pd.DataFrame(rows, columns=columns)


def _monitor_path(out: Path, algo: str, run_dir: str, size: int, seed: int) -> Path:
    candidates = [Path(run_dir)] if run_dir else []
    candidates.append(out / "logs" / algo / f"DeepSea-v0_size{size}_{seed + 1}")
    for folder in candidates:
        if (folder / "0.monitor.csv").is_file():
            return folder / "0.monitor.csv"
    raise FileNotFoundError(f"no 0.monitor.csv for {algo} N={size} seed {seed} in {[str(c) for c in candidates]}")


def median_solved(values: Sequence[int | None]) -> float:
    """Median over seeds with unsolved runs counted as infinitely late (inf when at least half are unsolved)."""
    ordered = sorted(math.inf if value is None else float(value) for value in values)
    return float(np.median(ordered)) if ordered else math.nan


def growth_exponent(runs: Sequence[Run], threshold: float = 0.9) -> float:
    """
    Least-squares slope of log(median episodes to solve) on log N over the sizes whose median is finite (solved on at
    least half the seeds): episodes to solve grow as ~N^slope. NaN with fewer than two such sizes.
    """
    points = [
        (size, median_solved([run.solved_at[threshold] for run in runs if run.size == size]))
        for size in sorted({run.size for run in runs})
    ]
    finite = [(size, median) for size, median in points if math.isfinite(median)]
    if len(finite) < 2:
        return math.nan
    sizes, medians = zip(*finite, strict=True)
    return float(np.polyfit(np.log(sizes), np.log(medians), 1)[0])


def scores(runs: Sequence[Run], sizes: Sequence[int], threshold: float) -> dict[int, float]:
    """:return: ``{seed: bsuite score}``: fraction of ``sizes`` whose run counts (sizes not run count as failures)"""
    seeds = sorted({run.seed for run in runs})
    by_key = {(run.size, run.seed): run for run in runs}
    return {
        seed: float(np.mean([(size, seed) in by_key and by_key[(size, seed)].counts(threshold) for size in sizes]))
        for seed in seeds
    }


def _nanmean(values: Sequence[float]) -> float:
    finite = [value for value in values if math.isfinite(value)]
    return float(np.mean(finite)) if finite else math.nan


def _fmt(value: float, digits: int = 0) -> str:
    if value is None or not math.isfinite(value):
        return "-" if value is None or math.isnan(value) else "not solved"
    return f"{value:.{digits}f}"


def report(runs: Sequence[Run], sizes: Sequence[int], every_episode: bool = False) -> str:
    """:return: the Markdown report (score table, then one table per algorithm)"""
    rule = "first episode" if every_episode else "first episode bsuite logs"
    lines = ["# DeepSea scaling (bsuite scoring)", ""]
    lines += [
        f"Solve time = {rule} with running bad-episode fraction < threshold. A size counts when solved before",
        f"2^N + {BSUITE_FORGIVENESS:g} episodes and within the budget; score = fraction of the {len(sizes)} sizes of the",
        f"sweep ({min(sizes)}..{max(sizes)}) that count, mean over seeds [per seed]; sizes not run count as failures.",
        "",
        "Growth: least-squares slope of log(median episodes to solve @0.9) on log N over the sizes with a finite median.",
        "",
        "| algo | sizes run | runs | score @0.9 | score @0.8 | runs that count @0.9 | growth N^k @0.9 | wall-clock h (sum) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    algos = list(dict.fromkeys(run.algo for run in runs))
    for algo in algos:
        part = [run for run in runs if run.algo == algo]
        run_sizes = sorted({run.size for run in part})
        cells = [algo, f"{len(run_sizes)} of {len(sizes)} ({', '.join(map(str, run_sizes))})", str(len(part))]
        for threshold in THRESHOLDS:
            per_seed = scores(part, sizes, threshold)
            cells.append(f"{np.mean(list(per_seed.values())):.3f} [{', '.join(f'{v:.3f}' for v in per_seed.values())}]")
        cells.append(f"{sum(run.counts(0.9) for run in part)}/{len(part)}")
        cells.append(_fmt(growth_exponent(part), 2))
        cells.append(f"{np.nansum([run.wall_clock_s for run in part]) / 3600:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    for algo in algos:
        part = [run for run in runs if run.algo == algo]
        lines += ["", f"## {algo}", ""]
        lines += [
            "| N | seeds | episodes to solve @0.9 (median) | per seed @0.9 | per seed @0.8 | counts @0.9 | "
            "mean depth (all episodes) | mean depth before solved | episodes run | wall-clock s per run |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for size in sorted({run.size for run in part}):
            at = sorted((run for run in part if run.size == size), key=lambda run: run.seed)
            seed_text = {t: ", ".join(_fmt(float(r.solved_at[t] or math.inf)) for r in at) for t in THRESHOLDS}
            cells = [str(size), str(len(at)), _fmt(median_solved([run.solved_at[0.9] for run in at]))]
            cells += [seed_text[0.9], seed_text[0.8], f"{sum(run.counts(0.9) for run in at)}/{len(at)}"]
            cells.append(_fmt(_nanmean([run.mean_depth for run in at]), 2))
            cells.append(_fmt(_nanmean([run.mean_depth_before_solved for run in at]), 2))
            cells.append(", ".join(str(run.episodes) for run in at))
            cells.append(", ".join(_fmt(run.wall_clock_s) for run in at))
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(runs: Sequence[Run], path: Path, title: str = "DeepSea: episodes to solve (bsuite, threshold 0.9)") -> None:
    """Log-log plot of episodes to solve against N, with the reference lines, and the mean depth before solving."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_depth) = plt.subplots(1, 2, figsize=(11, 4.5), gridspec_kw=dict(width_ratios=[3, 2]))
    all_sizes = sorted({run.size for run in runs}) or [10]
    grid = np.geomspace(min(min(all_sizes), 10), max(max(all_sizes), 50), 100)
    for index, algo in enumerate(dict.fromkeys(run.algo for run in runs)):
        color = f"C{index}"
        part = [run for run in runs if run.algo == algo]
        solved = [(run.size, run.solved_at[0.9]) for run in part if run.solved_at[0.9] is not None]
        unsolved = [(run.size, run.episodes) for run in part if run.solved_at[0.9] is None]
        if solved:
            ax.scatter(*zip(*solved, strict=True), color=color, alpha=0.5, s=18)
        if unsolved:
            ax.scatter(*zip(*unsolved, strict=True), color=color, marker="^", facecolors="none", s=30)
        sizes = sorted({run.size for run in part})
        medians = [median_solved([run.solved_at[0.9] for run in part if run.size == size]) for size in sizes]
        finite = [(size, value) for size, value in zip(sizes, medians, strict=True) if math.isfinite(value)]
        if finite:
            ax.plot(*zip(*finite, strict=True), color=color, marker="o", label=f"{algo} (median over seeds)")
        depth = [_nanmean([run.mean_depth_before_solved for run in part if run.size == size]) for size in sizes]
        if any(math.isfinite(value) for value in depth):
            ax_depth.plot(sizes, depth, color=color, marker="o", label=algo)
    for (label, coefficient, exponent), style in zip(REFERENCES, ("--", ":"), strict=True):
        ax.plot(grid, coefficient * grid**exponent, color="grey", linestyle=style, label=label)
    ax.plot(grid, 2**grid + BSUITE_FORGIVENESS, color="black", linewidth=0.8, label="$2^N + 100$ (bsuite's limit)")
    ax.axhline(BSUITE_NUM_EPISODES, color="black", linestyle="-.", linewidth=0.8, label="10,000 episodes")
    ax.scatter([], [], color="grey", marker="^", facecolors="none", label="not solved (at its last episode)")
    ax.scatter([], [], color="grey", alpha=0.5, s=18, label="one seed")
    ax.set(xscale="log", yscale="log", xlabel="N (DeepSea size)", ylabel="episodes to solve", title=title)
    ax.set_ylim(1, 1e6)
    ticks = [size for size in (10, 15, 20, 30, 40, 50) if grid[0] <= size <= grid[-1]]
    ax.set_xticks(ticks, [str(size) for size in ticks])
    ax.minorticks_off()
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(True, which="both", alpha=0.3)
    ax_depth.axhline(1.0, color="grey", linestyle="--", label="uniform random (~1)")
    ax_depth.set(xlabel="N", ylabel="mean depth on the diagonal", title="per episode, before solving (@0.9)")
    ax_depth.legend(fontsize=7)
    ax_depth.grid(True, alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("folders", nargs="+", type=Path, help="harness output folders (or their results.csv)")
    parser.add_argument("--sizes", nargs="+", type=int, default=list(BSUITE_SIZES), help="sizes of the sweep (score)")
    parser.add_argument("--every-episode", action="store_true", help="solve time: first episode, not first logged")
    parser.add_argument("--png", type=Path, default=None, help="write the log-log plot here")
    parser.add_argument("--text", type=Path, default=None, help="also write the report here")
    args = parser.parse_args(argv)
    runs = load_runs(args.folders, every_episode=args.every_episode)
    text = report(runs, args.sizes, every_episode=args.every_episode)
    print(text, end="")
    if args.text is not None:
        args.text.write_text(text)
    if args.png is not None:
        plot(runs, args.png)
    return 0


if __name__ == "__main__":
    sys.exit(main())
