"""
Comparison harness: BDQN, DQN and DDQN over environments and seeds, trained by the zoo's own training code.

Every run is one ``train.py`` process (:func:`sb3_bdqn.zoo.train_main`, i.e. rl-zoo3's ``train()``), launched as
``python -c "from sb3_bdqn.zoo import train_main; train_main()" --algo A --env E --seed S -n BUDGET
-f OUT/logs/A/ENV/seed_S --eval-freq F --eval-episodes K [--conf-file CONF_DIR/A.yml] [zoo flags]``, so the runs use
exactly the presets and code path of ``python train.py``. Each run leaves the zoo's Monitor log
(``0.monitor.csv``, with the ``bad_episode`` / ``treasure`` columns on DeepSea when the preset sets
``monitor_kwargs``), ``evaluations.npz`` (EvalCallback), the final model, and a ``result.json`` marker written by
the harness once the process succeeded: a rerun skips the runs that have one.

Outputs in ``OUT``: ``results.csv`` (one row per run), ``curves_<env>.png`` (mean over seeds and 95% bootstrap
interval, x axis in environment steps) and ``summary.md`` (IQM and stratified-bootstrap 95% CIs from ``rliable``,
per environment and, min/max-normalised per environment, across environments).

Example (DeepSea presets of ``benchmarks/hyperparams``, 3 seeds, 2 sizes)::

    python -m sb3_bdqn.benchmark --algos bdqn dqn ddqn --envs DeepSea-v0@size=10 DeepSea-v0@size=14 \\
        --seeds 0 1 2 -n 20000 28000 --conf-dir benchmarks/hyperparams --out benchmarks/results/deepsea

Everything after a lone ``--`` goes to the zoo unchanged (e.g. ``-- -params learning_starts:100``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import time
import warnings
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

#: Per-run columns of ``results.csv`` (DeepSea columns are empty for other environments)
RESULT_COLUMNS = (
    "algo",
    "env",
    "env_id",
    "env_kwargs",
    "seed",
    "budget",
    "timesteps",
    "episodes",
    "final_eval_mean",
    "final_eval_std",
    "train_return_last10pct",
    "wall_clock_s",
    "episodes_to_solve_0.8",
    "episodes_to_solve_0.9",
    "bad_episode_fraction",
    "treasures",
    "status",
    "run_dir",
)
#: Name of the marker a finished run leaves in its folder
MARKER = "result.json"
#: Code run in each training subprocess: the project's ``train.py`` entry point
TRAIN_CODE = "from sb3_bdqn.zoo import train_main; train_main()"


@dataclass(frozen=True)
class EnvSpec:
    """
    An environment of the sweep: a gymnasium id and constructor kwargs, written ``ID[@key=value[,key=value]]``.

    :param env_id: gymnasium id, e.g. ``DeepSea-v0``
    :param items: constructor kwargs as ``(key, value)`` pairs (passed to the zoo as ``--env-kwargs key:value``)
    """

    env_id: str
    items: tuple[tuple[str, Any], ...] = ()

    @property
    def kwargs(self) -> dict[str, Any]:
        """Constructor kwargs."""
        return dict(self.items)

    @classmethod
    def parse(cls, text: str) -> EnvSpec:
        """
        :param text: ``ID`` or ``ID@key=value,key=value`` (values are parsed as YAML scalars: ``size=10`` is an int)
        :return: the spec
        """
        env_id, _, rest = text.partition("@")
        kwargs: dict[str, Any] = {}
        for item in filter(None, rest.split(",")):
            key, sep, value = item.partition("=")
            if not sep:
                raise ValueError(f"env kwarg {item!r} of {text!r} is not key=value")
            kwargs[key.strip()] = yaml.safe_load(value)
        return cls(env_id, tuple(kwargs.items()))

    @property
    def label(self) -> str:
        """Name in tables and plot titles, e.g. ``DeepSea-v0@size=10``."""
        if not self.kwargs:
            return self.env_id
        return self.env_id + "@" + ",".join(f"{key}={value}" for key, value in self.kwargs.items())

    @property
    def tag(self) -> str:
        """File-system safe name, e.g. ``DeepSea-v0_size10``."""
        text = self.env_id.replace("/", "-") + "".join(f"_{key}{value}" for key, value in self.kwargs.items())
        return "".join(char if char.isalnum() or char in "-_." else "-" for char in text)

    def zoo_args(self) -> list[str]:
        """:return: ``--env ID [--env-kwargs key:value ...]``"""
        args = ["--env", self.env_id]
        if self.kwargs:
            args += ["--env-kwargs", *(f"{key}:{value!r}" for key, value in self.kwargs.items())]
        return args


@dataclass(frozen=True)
class RunSpec:
    """
    One training run of the sweep.

    :param algo: ``bdqn``, ``dqn`` or ``ddqn`` (any zoo algorithm works)
    :param env: the environment
    :param seed: the zoo's ``--seed``
    :param budget: environment steps (the zoo's ``-n``)
    :param eval_freq: the zoo's ``--eval-freq`` (steps; <= 0 disables evaluation)
    :param eval_episodes: the zoo's ``--eval-episodes``
    :param conf_file: hyperparameter file (``--conf-file``); None: the project's default (as ``train.py``)
    :param run_dir: folder given to the zoo as ``-f``; the zoo writes ``run_dir/ALGO/ENVNAME_1/``
    """

    algo: str
    env: EnvSpec
    seed: int
    budget: int
    eval_freq: int
    eval_episodes: int
    conf_file: Path | None
    run_dir: Path

    def command(self, num_threads: int, zoo_args: Sequence[str] = ()) -> list[str]:
        """
        :param num_threads: torch threads of the training process (``--num-threads``)
        :param zoo_args: extra zoo flags, appended as given
        :return: the training command line
        """
        cmd = [sys.executable, "-c", TRAIN_CODE, "--algo", self.algo, *self.env.zoo_args()]
        cmd += ["--seed", str(self.seed), "-n", str(self.budget), "-f", str(self.run_dir)]
        cmd += ["--eval-freq", str(self.eval_freq), "--eval-episodes", str(self.eval_episodes)]
        cmd += ["--num-threads", str(num_threads), "--verbose", "0"]
        if self.conf_file is not None:
            cmd += ["--conf-file", str(self.conf_file)]
        return [*cmd, *zoo_args]

    @property
    def finished(self) -> bool:
        """Whether the run left its marker (a rerun skips it)."""
        return (self.run_dir / MARKER).is_file()

    def log_dir(self) -> Path | None:
        """:return: the zoo's folder of this run (monitor, evaluations, model), or None before it exists"""
        candidates = sorted(path.parent for path in self.run_dir.glob(f"{self.algo}/*/*.monitor.csv"))
        return candidates[-1] if candidates else None


def preset_budget(algo: str, env_id: str, conf_file: Path | None) -> int:
    """
    The ``n_timesteps`` of the preset the zoo will use (the budget when ``-n`` is not given).

    :param algo: algorithm
    :param env_id: gymnasium id
    :param conf_file: hyperparameter file, None for the project's / zoo's default one
    :return: the budget in environment steps
    """
    if conf_file is None:
        from sb3_bdqn.zoo import default_conf_file

        conf_file = default_conf_file(algo, env_id)
    if conf_file is None:
        import rl_zoo3

        conf_file = Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"
    with open(conf_file) as file:
        presets = yaml.safe_load(file) or {}
    section = presets.get(env_id, presets.get("default", {}))
    if "n_timesteps" not in section:
        raise ValueError(f"{conf_file} has no n_timesteps for {env_id}: pass -n")
    return int(float(section["n_timesteps"]))


# ----------------------------------------------------------------------------------------------------------------------
# Reading one run
# ----------------------------------------------------------------------------------------------------------------------
def load_monitor(log_dir: Path) -> dict[str, np.ndarray]:
    """
    Training episodes from the zoo's Monitor files (all of ``*.monitor.csv``, merged in wall-clock order).

    :param log_dir: the zoo's run folder
    :return: columns of the Monitor log (``r``, ``l``, ``t`` and the ``info_keywords``), plus ``steps``: the
        environment step at which each episode ended (cumulative sum of ``l``)
    """
    import pandas as pd

    frames = [pd.read_csv(path, skiprows=1) for path in sorted(log_dir.glob("*.monitor.csv"))]
    frames = [frame for frame in frames if len(frame) > 0]
    if not frames:
        return {"r": np.zeros(0), "l": np.zeros(0), "t": np.zeros(0), "steps": np.zeros(0)}
    data = pd.concat(frames).sort_values("t", kind="stable")
    columns = {str(name): data[name].to_numpy() for name in data.columns}
    columns["steps"] = np.cumsum(columns["l"])
    return columns


def load_evaluations(log_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """
    :param log_dir: the zoo's run folder
    :return: ``(timesteps, returns)`` of the EvalCallback, shapes ``(n_evals,)`` and ``(n_evals, n_episodes)``;
        empty when evaluation was off
    """
    path = log_dir / "evaluations.npz"
    if not path.is_file():
        return np.zeros(0), np.zeros((0, 0))
    with np.load(path) as data:
        return data["timesteps"], data["results"]


def run_metrics(run: RunSpec) -> dict[str, Any]:
    """
    Per-run numbers for ``results.csv`` from the run's logs.

    :param run: a finished run
    :return: a row of :data:`RESULT_COLUMNS` (wall clock and status excluded)
    """
    from sb3_bdqn.envs.deep_sea_scoring import bad_episode_fraction, episodes_to_solve

    log_dir = run.log_dir()
    row: dict[str, Any] = dict(
        algo=run.algo, env=run.env.label, env_id=run.env.env_id, env_kwargs=json.dumps(run.env.kwargs), seed=run.seed
    )
    row.update(budget=run.budget, run_dir=str(log_dir or run.run_dir))
    if log_dir is None:
        return row
    monitor = load_monitor(log_dir)
    returns = monitor["r"]
    n_last = max(1, math.ceil(0.1 * len(returns)))
    row.update(timesteps=int(monitor["steps"][-1]) if len(returns) else 0, episodes=len(returns))
    row["train_return_last10pct"] = float(returns[-n_last:].mean()) if len(returns) else math.nan
    _, eval_returns = load_evaluations(log_dir)
    if len(eval_returns):
        row.update(final_eval_mean=float(eval_returns[-1].mean()), final_eval_std=float(eval_returns[-1].std()))
    if "bad_episode" in monitor:
        bad = monitor["bad_episode"]
        row["episodes_to_solve_0.8"] = episodes_to_solve(bad, threshold=0.8)
        row["episodes_to_solve_0.9"] = episodes_to_solve(bad, threshold=0.9)
        row["bad_episode_fraction"] = float(bad_episode_fraction(bad)[-1]) if len(bad) else math.nan
    if "treasure" in monitor:
        row["treasures"] = int(np.sum(monitor["treasure"]))
    return row


def finished_row(run: RunSpec, status: str = "done") -> dict[str, Any]:
    """
    :param run: a finished run
    :param status: the ``status`` column
    :return: its row of ``results.csv``, with the wall clock recorded in its marker
    """
    return {
        **run_metrics(run),
        "wall_clock_s": json.loads((run.run_dir / MARKER).read_text())["wall_clock_s"],
        "status": status,
    }


def execute(run: RunSpec, num_threads: int, zoo_args: Sequence[str]) -> dict[str, Any]:
    """
    Train one run (unless it is finished) and return its row.

    An unfinished run folder (crashed or interrupted before) is deleted first so that the zoo starts afresh.
    The process's output goes to ``run_dir/train.log``.

    :param run: the run
    :param num_threads: torch threads (and ``OMP_NUM_THREADS``) of the training process
    :param zoo_args: extra zoo flags
    :return: the row of ``results.csv``
    """
    if run.finished:
        return finished_row(run, status="done (skipped)")
    if run.run_dir.exists():
        shutil.rmtree(run.run_dir)
    run.run_dir.mkdir(parents=True)
    command = run.command(num_threads, zoo_args)
    env = {**os.environ, "OMP_NUM_THREADS": str(num_threads), "MKL_NUM_THREADS": str(num_threads)}
    start = time.perf_counter()
    with open(run.run_dir / "train.log", "w") as log:
        log.write(" ".join(command) + "\n")
        log.flush()
        result = subprocess.run(command, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=run.run_dir, check=False)
    wall_clock = time.perf_counter() - start
    row = run_metrics(run)
    row["wall_clock_s"] = wall_clock
    if result.returncode != 0:
        row["status"] = f"failed (exit {result.returncode}, see {run.run_dir / 'train.log'})"
        return row
    (run.run_dir / MARKER).write_text(json.dumps(dict(wall_clock_s=wall_clock, command=command), indent=2))
    row["status"] = "done"
    return row


# ----------------------------------------------------------------------------------------------------------------------
# Learning curves
# ----------------------------------------------------------------------------------------------------------------------
def training_curve(monitor: dict[str, np.ndarray], grid: np.ndarray, key: str = "r") -> np.ndarray:
    """
    A training-episode quantity on a grid of environment steps: the mean over the last 5% of episodes
    (at least one) ending at or before each grid point; NaN before the first episode.

    :param monitor: :func:`load_monitor` output
    :param grid: environment steps
    :param key: Monitor column (``r`` = return)
    :return: values on ``grid``
    """
    values, steps = monitor[key].astype(np.float64), monitor["steps"]
    if values.size == 0:
        return np.full(grid.shape, np.nan)
    window = max(1, len(values) // 20)
    cumulative = np.concatenate(([0.0], np.cumsum(values)))
    ends = np.searchsorted(steps, grid, side="right")  # episodes ended at or before each grid point
    starts = np.maximum(ends - window, 0)
    counts = ends - starts
    with np.errstate(invalid="ignore", divide="ignore"):
        curve = (cumulative[ends] - cumulative[starts]) / counts
    return np.where(counts > 0, curve, np.nan)


def mean_and_interval(curves: np.ndarray, reps: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Mean over seeds and 95% percentile-bootstrap interval (``scipy.stats.bootstrap``) at each point.

    :param curves: ``(n_seeds, n_points)``, NaN where a run has no value
    :param reps: bootstrap resamples
    :param seed: bootstrap random seed
    :return: ``(mean, low, high)``; the interval is NaN where fewer than two seeds have a value
    """
    from scipy import stats

    mean = np.full(curves.shape[1], np.nan)
    low, high = mean.copy(), mean.copy()
    finite = np.isfinite(curves).all(axis=0)
    if finite.any():
        mean[finite] = curves[:, finite].mean(axis=0)
    if curves.shape[0] >= 2 and finite.any():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # degenerate (constant) points
            result = stats.bootstrap(
                (curves[:, finite],), np.mean, axis=0, n_resamples=reps, confidence_level=0.95, method="percentile", rng=seed
            )
        low[finite], high[finite] = result.confidence_interval.low, result.confidence_interval.high
        constant = np.ptp(curves[:, finite], axis=0) == 0
        low[np.flatnonzero(finite)[constant]] = high[np.flatnonzero(finite)[constant]] = mean[finite][constant]
    return mean, low, high


def plot_env(env: EnvSpec, runs: Sequence[RunSpec], path: Path, points: int = 100, reps: int = 1000) -> None:
    """
    One PNG per environment: training return, evaluation return and (DeepSea) the running bad-episode fraction,
    each as the mean over seeds with a 95% bootstrap band, against environment steps.

    :param env: the environment
    :param runs: its finished runs (all algorithms)
    :param path: output PNG
    :param points: grid points of the training curves
    :param reps: bootstrap resamples
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_bdqn.envs.deep_sea_scoring import bad_episode_fraction

    budget = max(run.budget for run in runs)
    grid = np.linspace(budget / points, budget, points)
    algos = sorted({run.algo for run in runs})
    logs = {id(run): run.log_dir() for run in runs}
    monitors = {id(run): load_monitor(log) for run in runs if (log := logs[id(run)]) is not None}
    deep_sea = any("bad_episode" in monitor for monitor in monitors.values())
    n_panels = 3 if deep_sea else 2
    fig, axes = plt.subplots(1, n_panels, figsize=(5 * n_panels, 3.8))
    for color, algo in zip(plt.rcParams["axes.prop_cycle"].by_key()["color"], algos, strict=False):
        algo_runs = [run for run in runs if run.algo == algo and id(run) in monitors]
        if not algo_runs:
            continue
        label = f"{algo} ({len(algo_runs)} seeds)"
        panels: list[tuple[np.ndarray, np.ndarray]] = [
            (grid, np.stack([training_curve(monitors[id(run)], grid) for run in algo_runs]))
        ]
        evals = [load_evaluations(log) for run in algo_runs if (log := logs[id(run)]) is not None]
        n_evals = min((len(steps) for steps, _ in evals), default=0)
        eval_curves = np.stack([returns[:n_evals].mean(axis=1) if n_evals else np.zeros(0) for _, returns in evals])
        panels.append((evals[0][0][:n_evals] if n_evals else np.zeros(0), eval_curves))
        if deep_sea:
            fractions = []
            for run in algo_runs:
                monitor = monitors[id(run)]
                fraction = bad_episode_fraction(monitor.get("bad_episode", np.ones(len(monitor["r"]))))
                fractions.append(_value_at(monitor["steps"], fraction, grid))
            panels.append((grid, np.stack(fractions)))
        for axis, (x, curves) in zip(axes, panels, strict=False):
            if x.size == 0:
                continue
            mean, low, high = mean_and_interval(curves, reps)
            axis.plot(x, mean, color=color, label=label)
            axis.fill_between(x, low, high, color=color, alpha=0.2, linewidth=0)
    titles = ["training return (last 5% of episodes)", "evaluation return (EvalCallback)", "running bad-episode fraction"]
    for axis, title in zip(axes, titles, strict=False):
        axis.set_title(title, fontsize=10)
        axis.set_xlabel("environment steps")
        axis.grid(alpha=0.3)
    if deep_sea:
        for threshold in (0.8, 0.9):
            axes[2].axhline(threshold, color="grey", linestyle="--", linewidth=0.8)
        axes[2].set_ylim(-0.02, 1.02)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{env.label}: mean over seeds, 95% bootstrap interval", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _value_at(steps: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Last value recorded at or before each grid step (NaN before the first)."""
    index = np.searchsorted(steps, grid, side="right") - 1
    return np.where(index >= 0, values[np.maximum(index, 0)] if values.size else np.nan, np.nan)


# ----------------------------------------------------------------------------------------------------------------------
# Summary (rliable)
# ----------------------------------------------------------------------------------------------------------------------
def iqm_with_ci(scores: dict[str, np.ndarray], reps: int) -> dict[str, tuple[float, float, float]]:
    """
    IQM and its stratified-bootstrap 95% CI (``rliable.library.get_interval_estimates`` with
    ``rliable.metrics.aggregate_iqm``).

    :param scores: ``{algo: (n_runs, n_tasks) scores}``
    :param reps: bootstrap resamples (seeded: the summary is reproducible)
    :return: ``{algo: (iqm, ci_low, ci_high)}``
    """
    from rliable import library as rly
    from rliable import metrics

    def aggregate(matrix: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(matrix)])

    # rliable's StratifiedBootstrap draws its resampling indices from NumPy's global RNG (np.random.choice) and
    # ignores random_state: seed the global RNG for the call and restore it afterwards.
    global_state = np.random.get_state()
    np.random.seed(0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            points, intervals = rly.get_interval_estimates(scores, aggregate, reps=reps, random_state=np.random.RandomState(0))
    finally:
        np.random.set_state(global_state)
    return {algo: (float(points[algo][0]), float(intervals[algo][0, 0]), float(intervals[algo][1, 0])) for algo in scores}


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def _median_episodes(values: Sequence[Any]) -> str:
    """Median over seeds of ``episodes_to_solve`` where unsolved counts as infinitely late."""
    finite = [float(value) for value in values if value is not None and math.isfinite(float(value))]
    ordered = sorted(finite) + [math.inf] * (len(values) - len(finite))
    if not ordered:
        return "-"
    median = float(np.median(ordered))
    return "not solved" if not math.isfinite(median) else f"{median:.0f}"


def write_summary(rows: Sequence[dict[str, Any]], envs: Sequence[EnvSpec], path: Path, reps: int) -> None:
    """
    Markdown summary: per environment, IQM with 95% stratified-bootstrap CIs over seeds of the final evaluation
    return and of the last-10% training return (and the DeepSea scores); then the IQM across environments of the
    scores min/max-normalised per environment (over all runs of that environment).

    :param rows: rows of ``results.csv`` (finished runs)
    :param envs: the environments, in sweep order
    :param path: output file
    :param reps: bootstrap resamples
    """
    import pandas as pd

    data = pd.DataFrame([row for row in rows if str(row.get("status", "")).startswith("done")], columns=RESULT_COLUMNS)
    lines = ["# Benchmark summary", ""]
    lines += [f"{len(data)} finished runs. IQM = interquartile mean over seeds; [a, b] = 95% stratified-bootstrap CI"]
    lines += [f"(rliable, {reps} resamples). Training return: mean over the last 10% of training episodes.", ""]
    metrics = (("final_eval_mean", "final eval return"), ("train_return_last10pct", "training return (last 10%)"))
    for env in envs:
        table = data[data["env"] == env.label]
        if table.empty:
            continue
        algos = sorted(table["algo"].unique())
        estimates = {
            column: iqm_with_ci({a: _scores(table, a, column) for a in algos if _scores(table, a, column).size}, reps)
            for column, _ in metrics
        }
        deep_sea = table["bad_episode_fraction"].notna().any()
        header = ["algo", "seeds", "budget"] + [f"IQM {name}" for _, name in metrics] + ["median wall-clock s"]
        if deep_sea:
            header += ["episodes to solve @0.8 (median, solved)", "@0.9 (median, solved)", "bad-episode fraction (mean)"]
        lines += [f"## {env.label}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for algo in algos:
            part = table[table["algo"] == algo]
            cells = [algo, str(len(part)), _fmt(int(part["budget"].max()))]
            for column, _ in metrics:
                point, low, high = estimates[column].get(algo, (math.nan, math.nan, math.nan))
                cells.append(f"{_fmt(point)} [{_fmt(low)}, {_fmt(high)}]")
            cells.append(_fmt(float(part["wall_clock_s"].median()), 3))
            if deep_sea:
                for threshold in ("0.8", "0.9"):
                    solved = part[f"episodes_to_solve_{threshold}"]
                    values = [None if pd.isna(value) else value for value in solved]
                    cells.append(f"{_median_episodes(values)} ({int(solved.notna().sum())}/{len(part)})")
                cells.append(_fmt(float(part["bad_episode_fraction"].mean())))
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    lines += _aggregate_lines(data, envs, reps)
    path.write_text("\n".join(lines) + "\n")


def _scores(table: Any, algo: str, column: str) -> np.ndarray:
    values = table.loc[table["algo"] == algo, column].dropna().to_numpy(dtype=np.float64)
    return values.reshape(-1, 1)


def _aggregate_lines(data: Any, envs: Sequence[EnvSpec], reps: int) -> list[str]:
    """IQM across environments of per-environment min/max-normalised scores (seeds present in every env only)."""
    labels = [env.label for env in envs if (data["env"] == env.label).any()]
    if len(labels) < 2:
        return []
    lines = ["## Aggregate over environments", ""]
    lines += ["Scores normalised per environment to [0, 1] by the min and max over all runs of that environment.", ""]
    lines += ["| metric | " + " | ".join(sorted(data["algo"].unique())) + " |", "|" + "---|" * (1 + data["algo"].nunique())]
    for column, name in (("final_eval_mean", "final eval return"), ("train_return_last10pct", "training return")):
        normalised = data[["algo", "env", "seed", column]].dropna().copy()
        for label in labels:
            mask = normalised["env"] == label
            low, high = normalised.loc[mask, column].min(), normalised.loc[mask, column].max()
            normalised.loc[mask, column] = 0.0 if high == low else (normalised.loc[mask, column] - low) / (high - low)
        scores = {}
        for algo in sorted(data["algo"].unique()):
            part = normalised[normalised["algo"] == algo].pivot_table(index="seed", columns="env", values=column)
            part = part.reindex(columns=labels).dropna()  # seeds finished in every environment
            if len(part):
                scores[algo] = part.to_numpy(dtype=np.float64)
        estimates = iqm_with_ci(scores, reps) if scores else {}
        cells = [
            f"{_fmt(estimates[a][0])} [{_fmt(estimates[a][1])}, {_fmt(estimates[a][2])}] (n={len(scores[a])})"
            if a in estimates
            else "-"
            for a in sorted(data["algo"].unique())
        ]
        lines.append(f"| normalised {name} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def write_csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """
    :param rows: per-run rows
    :param path: output CSV with :data:`RESULT_COLUMNS`
    """
    import pandas as pd

    pd.DataFrame(list(rows), columns=RESULT_COLUMNS).to_csv(path, index=False)


# ----------------------------------------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------------------------------------
def make_parser() -> argparse.ArgumentParser:
    """:return: the harness's argument parser"""
    parser = argparse.ArgumentParser(
        prog="python -m sb3_bdqn.benchmark",
        description="Train {algos} x {envs} x {seeds} with the zoo (train.py) and summarise. "
        "Arguments after a lone '--' are passed to the zoo.",
    )
    parser.add_argument("--algos", nargs="+", default=["bdqn", "dqn", "ddqn"], help="algorithms (zoo names)")
    parser.add_argument(
        "--envs", nargs="+", default=["CartPole-v1"], help="environments, ID or ID@key=value,... (e.g. DeepSea-v0@size=10)"
    )
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("-n", "--n-timesteps", nargs="+", type=int, default=None, help="budget: one value or one per env")
    parser.add_argument("--eval-freq", type=int, default=None, help="evaluation period in steps (default: budget / 10)")
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument(
        "--conf-dir", type=Path, default=None, help="folder with {algo}.yml presets (default: those of train.py)"
    )
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results"), help="output folder")
    parser.add_argument("--jobs", type=int, default=1, help="training processes at a time")
    parser.add_argument("--num-threads", type=int, default=1, help="torch threads per training process")
    parser.add_argument("--curve-points", type=int, default=100, help="grid points of the training curves")
    parser.add_argument("--bootstrap-reps", type=int, default=2000, help="bootstrap resamples (curves and rliable)")
    parser.add_argument("--analyze-only", action="store_true", help="do not train: summarise the finished runs")
    return parser


def plan(args: argparse.Namespace) -> list[RunSpec]:
    """
    The runs of the sweep, ordered by environment, then seed, then algorithm (so a stopped sweep has whole seeds).

    :param args: parsed arguments
    :return: the runs
    """
    envs = [EnvSpec.parse(text) for text in args.envs]
    budgets = args.n_timesteps
    if budgets is not None and len(budgets) not in (1, len(envs)):
        raise SystemExit(f"-n takes one value or one per env ({len(envs)}), got {len(budgets)}")
    runs = []
    for index, env in enumerate(envs):
        for seed in args.seeds:
            for algo in args.algos:
                conf_file = None
                if args.conf_dir is not None:
                    candidate = args.conf_dir / f"{algo}.yml"
                    if not candidate.is_file():
                        raise SystemExit(f"--conf-dir {args.conf_dir} has no {algo}.yml")
                    conf_file = candidate.resolve()
                if budgets is None:
                    budget = preset_budget(algo, env.env_id, conf_file)
                else:
                    budget = budgets[0] if len(budgets) == 1 else budgets[index]
                eval_freq = args.eval_freq if args.eval_freq is not None else max(1, budget // 10)
                run_dir = (args.out / "logs" / algo / env.tag / f"seed_{seed}").resolve()
                runs.append(RunSpec(algo, env, seed, budget, eval_freq, args.eval_episodes, conf_file, run_dir))
    return runs


def main(argv: Sequence[str] | None = None) -> int:
    """
    Run the sweep, then write ``results.csv``, ``curves_<env>.png`` and ``summary.md`` in ``--out``.

    :param argv: arguments (default ``sys.argv[1:]``); those after a lone ``--`` go to the zoo
    :return: exit status (1 when a run failed)
    """
    from tqdm import tqdm

    argv = list(sys.argv[1:] if argv is None else argv)
    zoo_args: list[str] = []
    if "--" in argv:
        split = argv.index("--")
        argv, zoo_args = argv[:split], argv[split + 1 :]
    args = make_parser().parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    runs = plan(args)
    envs = list(dict.fromkeys(run.env for run in runs))

    rows: list[dict[str, Any]]
    if args.analyze_only:
        rows = [finished_row(run) for run in runs if run.finished]
    else:
        n_skip = sum(run.finished for run in runs)
        with tqdm(total=len(runs), desc=f"sweep ({n_skip} finished before)", unit="run") as progress:
            with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
                futures = {pool.submit(execute, run, args.num_threads, zoo_args): index for index, run in enumerate(runs)}
                finished: dict[int, dict[str, Any]] = {}
                for future in as_completed(futures):
                    run, row = runs[futures[future]], future.result()
                    finished[futures[future]] = row
                    progress.set_postfix_str(f"{run.algo} {run.env.label} seed {run.seed}: {row['status'][:20]}")
                    progress.update()
        rows = [finished[index] for index in range(len(runs))]  # in plan order

    write_csv(rows, args.out / "results.csv")
    done = {(row["algo"], row["env"], row["seed"]) for row in rows if str(row.get("status", "")).startswith("done")}
    n_plots = 0
    for env in envs:
        env_runs = [run for run in runs if run.env == env and (run.algo, env.label, run.seed) in done]
        if env_runs:
            plot_env(env, env_runs, args.out / f"curves_{env.tag}.png", args.curve_points, args.bootstrap_reps)
            n_plots += 1
    write_summary(rows, envs, args.out / "summary.md", args.bootstrap_reps)
    failed = [row for row in rows if not str(row.get("status", "")).startswith("done")]
    for row in failed:
        print(f"{row['algo']} {row['env']} seed {row['seed']}: {row['status']}", file=sys.stderr)
    print(f"wrote {args.out / 'results.csv'}, {args.out / 'summary.md'} and {n_plots} curve PNG(s)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
