"""
DeepSea scaling report: bsuite's score and episodes to solve against N, from the comparison harness's output.

Reads ``results.csv`` of one or more harness folders (``python -m sb3_bdqn.zoo.benchmark ... --out OUT``; without one,
e.g. while the sweep runs, the finished runs' ``result.json`` markers) and the Monitor log (``0.monitor.csv``:
``bad_episode`` and, when recorded, ``treasure`` and ``diagonal_depth``) of each finished DeepSea run, and prints per
algorithm (``algo``, or ``algo (folder)`` when several folders are given) and Deep Sea variant:

* Runs without a Monitor log (e.g. a committed sweep whose gitignored ``logs/`` is not on this machine) are read from
  their ``results.csv`` row (:func:`run_from_row`; one line per folder on stderr says how many): the harness's
  ``episodes_to_solve_0.9`` / ``_0.8`` (0.9 and 0.8 from episode 1, over every episode, as ``--every-episode``, not
  only the episodes bsuite logs), ``episodes``, ``mean_diagonal_depth`` and ``treasures``. What needs the log is
  unknown: the mean depth before solving (``-``), and bsuite's stochastic rule (0.8 from episode 100) wherever the
  harness's 0.8 solve is before episode 100 (``n/a``: counted as a failure in the score, which the table then marks
  as a lower bound; the 0.8 solve at episode 100 or later, or never, is that rule's solve too). The report's header
  says so whenever a run came from ``results.csv``.

* Variants, from each run's env kwargs (``env_kwargs`` of ``results.csv``, or the ``--env-kwargs`` of the marker's
  command): ``deep_sea`` (deterministic), ``deep_sea_stochastic`` (``deterministic=False``: slip and reward noise),
  and the ablations ``deep_sea (slip only)`` / ``deep_sea (reward noise only)`` (``slip`` / ``reward_noise`` set so
  that one noise source is on; not in bsuite). Runs whose other kwargs differ from the env's defaults (e.g.
  ``mapping_seed`` other than 42) carry them in the label, e.g. ``deep_sea (mapping_seed=7)``, so that different
  problems are never pooled; explicit flags that give one of bsuite's two variants count as that variant.
* Solve rules (:data:`RULES`): a run is solved at the first episode from ``min_episode`` on whose running
  bad-episode fraction is below the threshold. bsuite's rule for ``deep_sea`` is 0.9 from episode 1 (the
  alternative column: 0.8 from episode 1, bsuite's former default); for ``deep_sea_stochastic`` and the ablations
  0.8 from episode 100 (bsuite's ``deep_sea_stochastic`` analysis; alternative: 0.9 from episode 1). Solve times
  are bsuite's own (first episode that bsuite's logger writes, 1..10, 12, 14, 17, 20, 25, ..., with the fraction
  below the threshold); ``--every-episode`` uses the first episode instead (never later).
* bsuite's score per variant: a size counts for a seed when the run is solved (bsuite rule) before ``2^N + 100``
  episodes and within the run's budget (episodes <= min(budget / N, 10,000), bsuite's ``num_episodes``); the score
  of a seed is the fraction of the sweep's sizes (``--sizes``, default bsuite's 21: 10, 12, ..., 50) that count,
  sizes not run counting as failures; the table gives the mean over seeds and how many sizes were run.
* Sizes beyond bsuite's sweep (N > 50, e.g. 60 ... 120 with ``-n 20000*N``) are solved within their own budget
  (budget / N episodes, no 10,000 cap) and appear in the per-N tables, the growth exponent and the plot, but not in
  the score (unless named in ``--sizes``).
* per N: episodes to solve (bsuite rule; median over seeds, unsolved = infinitely late; and per seed, under both
  rules), the runs that count, the mean depth on the diagonal per episode (over all episodes, and over the episodes
  before the bsuite-rule solve: uniform random play gives 1 - 2^-N), the fraction of episodes that found the
  treasure, the episodes run and the wall-clock per run.

``--png`` draws episodes to solve (bsuite rule) against N on log-log axes, colour per algorithm and marker / line
style per variant (per-seed points, the median per N; unsolved runs as open triangles at their last episode; runs and
medians whose solve time is unknown, ``n/a``, left out), with the reference lines 10^-0.95 N^2.5 (Successor
Uncertainties' fitted scaling, SU paper code ``plot_scaling.py``), 10^-0.5 N^3 (Bootstrapped DQN + prior, as quoted
there from Osband et al. 2018), bsuite's dithering limit 2^N + 100, its 10,000-episode budget and the budgets of the
sizes beyond its sweep (shaded); a second panel shows the mean diagonal depth before solving.

Example::

    python benchmarks/deepsea_scaling.py benchmarks/results/deepsea_su --png docs/img/deepsea_su_scaling.png \\
        --text benchmarks/results/deepsea_su/scaling.md
"""

from __future__ import annotations

import argparse
import ast
import inspect
import json
import math
import re
import sys
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import pandas as pd

from sb3_bdqn.envs.deep_sea import DeepSea
from sb3_bdqn.envs.deep_sea_scoring import (
    BSUITE_FORGIVENESS,
    BSUITE_LEGACY_THRESHOLD,
    BSUITE_NUM_EPISODES,
    BSUITE_SIZES,
    BSUITE_SOLVED_THRESHOLD,
    bsuite_solve_rule,
    episodes_to_solve,
)
from sb3_bdqn.zoo.benchmark import EnvSpec

if TYPE_CHECKING:
    from matplotlib.figure import Figure

ENV_ID = "DeepSea-v0"
#: Largest size of bsuite's sweep: larger sizes are scored within their own budget
BSUITE_MAX_SIZE = max(BSUITE_SIZES)
#: Reference lines: (label, coefficient, exponent)
REFERENCES = (
    ("SU paper fit $10^{-0.95} N^{2.5}$", 10**-0.95, 2.5),
    ("BootDQN+prior $10^{-0.5} N^3$", 10**-0.5, 3.0),
)
DETERMINISTIC = "deep_sea"
STOCHASTIC = "deep_sea_stochastic"
#: Variant names by the effective (slip, reward_noise) flags of the env
VARIANT_NAMES = {
    (False, False): DETERMINISTIC,
    (True, True): STOCHASTIC,
    (True, False): "deep_sea (slip only)",
    (False, True): "deep_sea (reward noise only)",
}
#: Env kwargs that define the variant (or the axis of the sweep) rather than a label qualifier
_VARIANT_KWARGS = ("size", "deterministic", "slip", "reward_noise", "render_mode")
#: DeepSea's constructor defaults: other values of these kwargs change the problem
ENV_DEFAULTS = {
    name: parameter.default
    for name, parameter in inspect.signature(DeepSea.__init__).parameters.items()
    if name != "self" and parameter.default is not inspect.Parameter.empty
}


class Rule(NamedTuple):
    """A solve rule: solved at the first episode from ``min_episode`` on with running bad-episode fraction < threshold."""

    threshold: float
    min_episode: int

    @property
    def text(self) -> str:
        """E.g. ``< 0.9 from episode 1``."""
        return f"< {self.threshold:g} from episode {self.min_episode}"


def _bsuite_rule(deterministic: bool) -> Rule:
    rule = bsuite_solve_rule(deterministic)
    return Rule(float(rule["threshold"]), int(rule["min_episode"]))


#: ``{stochastic rule: (bsuite's rule, the alternative)}``: ``deep_sea`` (False) and the noisy variants (True)
RULES = {
    False: (_bsuite_rule(True), Rule(BSUITE_LEGACY_THRESHOLD, 1)),
    True: (_bsuite_rule(False), Rule(BSUITE_SOLVED_THRESHOLD, 1)),
}


@dataclass
class Run:
    """
    One finished DeepSea run.

    :param algo: algorithm label
    :param size: N
    :param seed: seed of the run
    :param budget_episodes: episodes a solve may take (budget / N, at most 10,000 for sizes of bsuite's sweep)
    :param episodes: episodes run
    :param wall_clock_s: wall-clock of the run
    :param solved_at: ``{threshold: episode}`` under the variant's two rules (:data:`RULES`; None = not solved)
    :param mean_depth: mean depth on the diagonal over all episodes
    :param mean_depth_before_solved: the same before the bsuite-rule solve
    :param variant: the Deep Sea variant (:func:`classify`)
    :param stochastic_rule: whether the variant is scored by bsuite's ``deep_sea_stochastic`` rule
    :param treasure_rate: fraction of episodes that found the treasure
    :param first_treasure: the first episode (1-based) that found it; None: none did, or no Monitor log says
    :param from_results_csv: read from its ``results.csv`` row, without a Monitor log (:func:`run_from_row`): solve
        times over every episode (the harness's), no mean depth before solving
    :param unavailable: thresholds of the variant's rules whose solve time is unknown without the Monitor log (not in
        ``solved_at``; such a run never counts under that rule)
    """

    algo: str
    size: int
    seed: int
    budget_episodes: int
    episodes: int
    wall_clock_s: float
    solved_at: dict[float, int | None] = field(default_factory=dict)
    mean_depth: float = math.nan
    mean_depth_before_solved: float = math.nan
    variant: str = DETERMINISTIC
    stochastic_rule: bool = False
    treasure_rate: float = math.nan
    first_treasure: int | None = None
    from_results_csv: bool = False
    unavailable: set[float] = field(default_factory=set)

    @property
    def rule(self) -> Rule:
        """bsuite's solve rule for the variant."""
        return RULES[self.stochastic_rule][0]

    @property
    def alt_rule(self) -> Rule:
        """The report's alternative solve rule for the variant."""
        return RULES[self.stochastic_rule][1]

    @property
    def solved(self) -> int | None:
        """Episode of the bsuite-rule solve (None = not solved)."""
        return self.solved_at.get(self.rule.threshold)

    def known(self, threshold: float | None = None) -> bool:
        """:return: whether the solve time under the rule (a key of ``solved_at``; None: bsuite's) is known"""
        return (self.rule.threshold if threshold is None else threshold) not in self.unavailable

    @property
    def beyond_bsuite(self) -> bool:
        """Whether N is larger than bsuite's sweep goes (then scored within the run's own budget)."""
        return self.size > BSUITE_MAX_SIZE

    def counts(self, threshold: float | None = None) -> bool:
        """
        :param threshold: the rule (a key of ``solved_at``); None: bsuite's rule for the variant
        :return: whether the run counts for bsuite's score (solved before 2^N + 100 and within the budget; never when
            the solve time is unknown, :meth:`known`)
        """
        solved = self.solved_at.get(self.rule.threshold if threshold is None else threshold)
        return solved is not None and solved <= self.budget_episodes and solved < 2**self.size + BSUITE_FORGIVENESS


def classify(kwargs: Mapping[str, Any]) -> tuple[str, bool]:
    """
    :param kwargs: env kwargs of a DeepSea run
    :return: the variant's label, and whether bsuite's stochastic rule scores it (any noise source on)
    """
    deterministic = bool(kwargs.get("deterministic", True))
    slip = not deterministic if kwargs.get("slip") is None else bool(kwargs["slip"])
    noise = not deterministic if kwargs.get("reward_noise") is None else bool(kwargs["reward_noise"])
    label = VARIANT_NAMES[(slip, noise)]
    others = [
        f"{key}={value}"
        for key, value in kwargs.items()
        if key not in _VARIANT_KWARGS and (key not in ENV_DEFAULTS or ENV_DEFAULTS[key] != value)
    ]
    if others:
        label = label[:-1] + ", " + ", ".join(others) + ")" if label.endswith(")") else f"{label} ({', '.join(others)})"
    return label, slip or noise


def read_monitor(path: Path) -> pd.DataFrame:
    """
    :param path: a run's ``0.monitor.csv``
    :return: the run's Monitor log, one row per episode: that file and, for a run resumed after a pause, the earlier
        parts' ``part<i>.0.monitor.csv`` beside it, in time order (SB3's ``load_results``)
    """
    from stable_baselines3.common.monitor import load_results

    return load_results(str(path.parent))


def budget_in_episodes(budget: int, size: int) -> int:
    """:return: the episodes of a budget of ``budget`` steps (at most bsuite's 10,000 for sizes of its sweep)"""
    episodes = int(budget) // size
    return episodes if size > BSUITE_MAX_SIZE else min(episodes, BSUITE_NUM_EPISODES)


def load_runs(folders: Sequence[Path], every_episode: bool = False) -> list[Run]:
    """
    :param folders: harness output folders (each with ``results.csv``) or ``results.csv`` files
    :param every_episode: solve time = first episode below the threshold (default: first episode bsuite logs)
    :return: the finished DeepSea runs, labelled ``algo`` or ``algo (folder)`` when several folders are read; a run
        of ``results.csv`` without a Monitor log from its row (:func:`run_from_row`), one line per folder on stderr
        saying how many
    :raises FileNotFoundError: a run without a Monitor log and without a ``results.csv`` row to stand in
    """
    runs: list[Run] = []
    csv_paths = [folder if folder.suffix == ".csv" else folder / "results.csv" for folder in folders]
    for csv_path in csv_paths:
        out = csv_path.parent
        has_csv = csv_path.is_file()
        table = pd.read_csv(csv_path) if has_csv else rows_from_markers(out)
        read, without_log = 0, 0
        for _, row in table.iterrows():
            if not str(row.get("status", "")).startswith("done") or row["env_id"] != ENV_ID:
                continue
            kwargs = json.loads(row["env_kwargs"]) if isinstance(row["env_kwargs"], str) else {}
            label = str(row["algo"]) if len(csv_paths) == 1 else f"{row['algo']} ({out.name})"
            run_dir = row.get("run_dir", "")
            run_dir = str(run_dir) if isinstance(run_dir, str) else ""
            read += 1
            try:
                monitor_path = _monitor_path(out, str(row["algo"]), run_dir, kwargs, int(row["seed"]))
            except FileNotFoundError as error:
                if not has_csv:
                    raise
                runs.append(run_from_row(label, row, kwargs, missing=str(error)))
                without_log += 1
                continue
            runs.append(_load_run(label, row, kwargs, read_monitor(monitor_path), every_episode))
        source = csv_path if has_csv else f"{out} (result.json markers)"
        print(f"{source}: {without_log} of {read} DeepSea runs read from results.csv without a monitor log", file=sys.stderr)
    return runs


def _number(row: pd.Series, column: str) -> float:
    """:return: the row's value in ``column`` as a float (NaN when absent or empty)"""
    value = row.get(column, math.nan)
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def run_from_row(label: str, row: pd.Series, kwargs: dict[str, Any], missing: str = "") -> Run:
    """
    A run from its ``results.csv`` row alone (no Monitor log). The harness's ``episodes_to_solve_0.9`` / ``_0.8`` are
    the first episode (from episode 1, over every episode: ``--every-episode``'s solve times, not bsuite's logged
    ones) with running bad-episode fraction < 0.9 / 0.8, empty when never; a solve past the budget is not looked at,
    as with a log. A rule from a later episode (bsuite's stochastic rule, 0.8 from episode 100) has the same solve
    when the harness's is at that episode or later, or never; before it, the solve is unknown (:attr:`Run.unavailable`).
    The mean depth before solving is NaN.

    :param label: algorithm label
    :param row: the run's ``results.csv`` row
    :param kwargs: its env kwargs
    :param missing: why there is no Monitor log (for the error)
    :raises FileNotFoundError: the row has no ``episodes`` (nothing to stand in for the log)
    """
    episodes = _number(row, "episodes")
    if not math.isfinite(episodes):
        raise FileNotFoundError(f"{missing}; and its results.csv row has no 'episodes' to stand in for the log")
    size = int(kwargs.get("size", 10))
    variant, stochastic = classify(kwargs)
    budget_episodes = budget_in_episodes(int(row["budget"]), size)
    wall = _number(row, "wall_clock_s")
    run = Run(label, size, int(row["seed"]), budget_episodes, int(episodes), wall, variant=variant)
    run.stochastic_rule, run.from_results_csv = stochastic, True
    # the harness writes bad_episode_fraction with the solve columns (empty solve = never below the threshold)
    has_flags = math.isfinite(_number(row, "bad_episode_fraction"))
    for rule in RULES[stochastic]:
        column = f"episodes_to_solve_{rule.threshold:g}"
        value = _number(row, column)
        if column not in row.index or not (has_flags or math.isfinite(value)):
            run.unavailable.add(rule.threshold)
        elif not math.isfinite(value) or value > budget_episodes:
            run.solved_at[rule.threshold] = None
        elif value >= rule.min_episode:
            run.solved_at[rule.threshold] = int(value)
        else:  # below the threshold before the rule looks: the first time from min_episode on needs the log
            run.unavailable.add(rule.threshold)
    run.mean_depth = _number(row, "mean_diagonal_depth")
    treasures = _number(row, "treasures")
    run.treasure_rate = treasures / episodes if episodes > 0 else math.nan
    return run


def _load_run(label: str, row: pd.Series, kwargs: dict[str, Any], monitor: pd.DataFrame, every_episode: bool) -> Run:
    size = int(kwargs.get("size", 10))
    variant, stochastic = classify(kwargs)
    bad = monitor["bad_episode"].to_numpy()
    budget_episodes = budget_in_episodes(int(row["budget"]), size)
    wall = float(row.get("wall_clock_s", math.nan))
    run = Run(label, size, int(row["seed"]), budget_episodes, len(bad), wall, variant=variant, stochastic_rule=stochastic)
    for rule in RULES[stochastic]:
        run.solved_at[rule.threshold] = episodes_to_solve(
            bad,
            threshold=rule.threshold,
            num_episodes=budget_episodes,
            logged_only=not every_episode,
            min_episode=rule.min_episode,
        )
    if "diagonal_depth" in monitor:
        depth = monitor["diagonal_depth"].to_numpy(dtype=np.float64)
        run.mean_depth = float(depth.mean()) if depth.size else math.nan
        before = depth[: run.solved - 1] if run.solved is not None else depth
        run.mean_depth_before_solved = float(before.mean()) if before.size else math.nan
    if "treasure" in monitor and len(monitor):
        treasures = monitor["treasure"].to_numpy(dtype=np.float64)
        run.treasure_rate = float(treasures.mean())
        hits = np.flatnonzero(treasures > 0)
        run.first_treasure = int(hits[0]) + 1 if hits.size else None
    return run


def _literal(text: str) -> Any:
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def command_env_kwargs(command: Sequence[str]) -> dict[str, Any] | None:
    """
    :param command: the training command of a run (``result.json``'s ``command``)
    :return: its ``--env-kwargs key:value ...`` (values as Python literals), None without ``--env-kwargs``
    """
    if "--env-kwargs" not in command:
        return None
    kwargs: dict[str, Any] = {}
    for item in command[command.index("--env-kwargs") + 1 :]:
        key, sep, value = item.partition(":")
        if item.startswith("-") or not sep:
            break
        kwargs[key] = _literal(value)
    return kwargs


def tag_env_kwargs(tag: str) -> dict[str, Any] | None:
    """
    :param tag: a DeepSea run folder's tag, e.g. ``DeepSea-v0_size20_deterministicFalse`` (``EnvSpec.tag``)
    :return: its env kwargs (DeepSea's constructor kwargs only), None when the tag is not made of them
    """
    keys = sorted(set(ENV_DEFAULTS) | set(_VARIANT_KWARGS), key=len, reverse=True)
    parts = re.split("_(" + "|".join(map(re.escape, keys)) + ")", tag.removeprefix(ENV_ID))
    if parts[0] != "" or any(value == "" for value in parts[2::2]):
        return None
    return {key: _literal(value) for key, value in zip(parts[1::2], parts[2::2], strict=True)}


def rows_from_markers(out: Path) -> pd.DataFrame:
    """
    ``results.csv``'s columns used here, from the finished runs' ``result.json`` markers (a sweep still running has
    no ``results.csv`` yet: the harness writes it at the end, or with ``--analyze-only``). The env kwargs come from
    the ``--env-kwargs`` of the marker's command, or else from the folder name.

    :param out: harness output folder
    :return: one row per finished DeepSea run in ``out/logs/<algo>/<TAG>_<K>/`` (e.g. ``DeepSea-v0_size10_1``)
    """
    rows = []
    for marker in sorted(out.glob(f"logs/*/{ENV_ID}_*_*/result.json")):
        run_dir = marker.parent
        tag, _, k_text = run_dir.name.rpartition("_")
        if not k_text.isdigit():
            continue
        content = json.loads(marker.read_text())
        command = [str(item) for item in content.get("command", [])]
        kwargs = command_env_kwargs(command)
        if kwargs is None:
            kwargs = tag_env_kwargs(tag)
        if kwargs is None or "size" not in kwargs:
            print(f"skipped {run_dir}: no DeepSea env kwargs in its command or name", file=sys.stderr)
            continue
        size = int(kwargs["size"])
        budget = int(command[command.index("-n") + 1]) if "-n" in command else BSUITE_NUM_EPISODES * size
        rows.append(
            dict(algo=run_dir.parent.name, env_id=ENV_ID, env_kwargs=json.dumps(kwargs))
            | dict(seed=int(k_text) - 1, budget=budget, wall_clock_s=content.get("wall_clock_s", math.nan))
            | dict(status="done", run_dir=str(run_dir))
        )
    columns = ["algo", "env_id", "env_kwargs", "seed", "budget", "wall_clock_s", "status", "run_dir"]
    return pd.DataFrame(rows, columns=columns)


def _monitor_path(out: Path, algo: str, run_dir: str, kwargs: Mapping[str, Any], seed: int) -> Path:
    candidates = [Path(run_dir)] if run_dir else []
    candidates.append(out / "logs" / algo / f"{EnvSpec(ENV_ID, tuple(kwargs.items())).tag}_{seed + 1}")
    for folder in candidates:
        if (folder / "0.monitor.csv").is_file():
            return folder / "0.monitor.csv"
    raise FileNotFoundError(f"no 0.monitor.csv for {algo} {dict(kwargs)} seed {seed} in {[str(c) for c in candidates]}")


def median_solved(values: Sequence[int | None]) -> float:
    """Median over seeds with unsolved runs counted as infinitely late (inf when at least half are unsolved)."""
    ordered = sorted(math.inf if value is None else float(value) for value in values)
    return float(np.median(ordered)) if ordered else math.nan


def _solved(run: Run, threshold: float | None) -> int | None:
    return run.solved if threshold is None else run.solved_at.get(threshold)


def median_of(runs: Sequence[Run], threshold: float | None = None) -> float:
    """:return: :func:`median_solved` of the runs' solve times under the rule, NaN when one of them is unknown"""
    if not all(run.known(threshold) for run in runs):
        return math.nan
    return median_solved([_solved(run, threshold) for run in runs])


#: Cell of a solve time that needs the Monitor log (:attr:`Run.unavailable`)
UNAVAILABLE = "n/a"


def _solve_cell(value: float, known: bool = True) -> str:
    return _fmt(value) if known else UNAVAILABLE


def growth_exponent(runs: Sequence[Run], threshold: float | None = None) -> float:
    """
    Least-squares slope of log(median episodes to solve) on log N over the sizes whose median is finite (solved on at
    least half the seeds, every solve time known): episodes to solve grow as ~N^slope. NaN with fewer than two such
    sizes.

    :param runs: runs of one variant
    :param threshold: the rule (a key of ``solved_at``); None: bsuite's rule for the variant
    """
    points = [
        (size, median_of([run for run in runs if run.size == size], threshold)) for size in sorted({run.size for run in runs})
    ]
    finite = [(size, median) for size, median in points if math.isfinite(median)]
    if len(finite) < 2:
        return math.nan
    sizes, medians = zip(*finite, strict=True)
    return float(np.polyfit(np.log(sizes), np.log(medians), 1)[0])


def scores(runs: Sequence[Run], sizes: Sequence[int], threshold: float | None = None) -> dict[int, float]:
    """
    :param runs: runs of one algorithm and variant
    :param sizes: the sizes of the sweep
    :param threshold: the rule (a key of ``solved_at``); None: bsuite's rule for the variant
    :return: ``{seed: bsuite score}``: fraction of ``sizes`` whose run counts (sizes not run, and runs whose solve
        time is unknown, :meth:`Run.known`, count as failures)
    """
    seeds = sorted({run.seed for run in runs})
    by_key = {(run.size, run.seed): run for run in runs}
    return {
        seed: float(np.mean([(size, seed) in by_key and by_key[(size, seed)].counts(threshold) for size in sizes]))
        for seed in seeds
    }


def _nanmean(values: Sequence[float]) -> float:
    finite = [value for value in values if math.isfinite(value)]
    return float(np.mean(finite)) if finite else math.nan


def _fmt(value: float | None, digits: int = 0) -> str:
    if value is None or not math.isfinite(value):
        return "-" if value is None or math.isnan(value) else "not solved"
    return f"{value:.{digits}f}"


def variants_of(runs: Sequence[Run]) -> list[str]:
    """:return: the variants of ``runs``: bsuite's two first, then the others in order of appearance"""
    present = list(dict.fromkeys(run.variant for run in runs))
    return [name for name in (DETERMINISTIC, STOCHASTIC) if name in present] + [
        name for name in present if name not in (DETERMINISTIC, STOCHASTIC)
    ]


def _groups(runs: Sequence[Run]) -> list[tuple[str, str, list[Run]]]:
    """:return: ``(algo, variant, runs)`` per algorithm and variant present, variants in :func:`variants_of` order"""
    algos = list(dict.fromkeys(run.algo for run in runs))
    groups = []
    for variant in variants_of(runs):
        for algo in algos:
            part = [run for run in runs if run.algo == algo and run.variant == variant]
            if part:
                groups.append((algo, variant, part))
    return groups


def _summary_row(algo: str, part: Sequence[Run], sizes: Sequence[int]) -> str:
    in_sweep = sorted({run.size for run in part if run.size in sizes})
    others = sorted({run.size for run in part if run.size not in sizes and not run.beyond_bsuite})
    beyond = sorted({run.size for run in part if run.size not in sizes and run.beyond_bsuite})
    sizes_cell = f"{len(in_sweep)} of {len(sizes)} ({', '.join(map(str, in_sweep))})"
    if others:
        sizes_cell += f"; not scored: {', '.join(map(str, others))}"
    if beyond:
        sizes_cell += f"; beyond bsuite's sweep (not scored): {', '.join(map(str, beyond))}"
    cells = [algo, sizes_cell, str(len(part))]
    for threshold in (part[0].rule.threshold, part[0].alt_rule.threshold):
        per_seed = scores(part, sizes, threshold)
        cell = f"{np.mean(list(per_seed.values())):.3f} [{', '.join(f'{v:.3f}' for v in per_seed.values())}]"
        unknown = sum(not run.known(threshold) for run in part if run.size in sizes)
        if unknown:
            cell += f" (lower bound: {unknown} {UNAVAILABLE} without a monitor log, counted as failures)"
        cells.append(cell)
    unknown = sum(not run.known() for run in part)
    cells.append(f"{sum(run.counts() for run in part)}/{len(part)}" + (f" ({unknown} {UNAVAILABLE})" if unknown else ""))
    cells.append(_fmt(growth_exponent(part), 2))
    cells.append(f"{np.nansum([run.wall_clock_s for run in part]) / 3600:.2f}")
    return "| " + " | ".join(cells) + " |"


def _first_treasure_cell(run: Run) -> str:
    if run.first_treasure is not None:
        return str(run.first_treasure)
    return "-" if run.from_results_csv or math.isnan(run.treasure_rate) else "none"  # "-": no log says


def _size_row(size: int, at: Sequence[Run], sizes: Sequence[int]) -> str:
    rule, alt = at[0].rule.threshold, at[0].alt_rule.threshold
    cells = [str(size), str(len(at)), _solve_cell(median_of(at), all(run.known() for run in at))]
    for threshold in (rule, alt):
        cells.append(
            ", ".join(_solve_cell(float(run.solved_at.get(threshold) or math.inf), run.known(threshold)) for run in at)
        )
    cells.append(f"{sum(run.counts() for run in at)}/{len(at)}")
    cells.append(_fmt(_nanmean([run.mean_depth for run in at]), 2))
    cells.append(_fmt(_nanmean([run.mean_depth_before_solved for run in at]), 2))
    cells.append(_fmt(_nanmean([run.treasure_rate for run in at]), 3))
    cells.append(", ".join(_first_treasure_cell(run) for run in at))
    cells.append(", ".join(str(run.episodes) for run in at))
    cells.append(", ".join(_fmt(run.wall_clock_s) for run in at))
    budgets = ", ".join(f"{budget:,}" for budget in sorted({run.budget_episodes for run in at}))
    if size > BSUITE_MAX_SIZE:
        note = f"beyond bsuite's sweep: own budget ({budgets} episodes)" + ("" if size in sizes else ", not scored")
    else:
        note = "" if size in sizes else "not in the scored sizes"
    from_csv = sum(run.from_results_csv for run in at)
    if from_csv:
        note = "; ".join(filter(None, [note, f"{from_csv} of {len(at)} from results.csv (no monitor log)"]))
    cells.append(note)
    return "| " + " | ".join(cells) + " |"


def report(runs: Sequence[Run], sizes: Sequence[int], every_episode: bool = False) -> str:
    """:return: the Markdown report (a score table per variant, then a per-N table per algorithm and variant)"""
    when = "first episode" if every_episode else "first episode bsuite logs"
    (det_rule, det_alt), (sto_rule, sto_alt) = RULES[False], RULES[True]
    intro = (
        f"Solve time = {when} (from the rule's first episode on) with running bad-episode fraction < threshold. "
        f"Rules: {DETERMINISTIC}: bsuite {det_rule.text}, alt {det_alt.text} (bsuite's former default); {STOCHASTIC} "
        f"and the ablations (not in bsuite): bsuite {sto_rule.text} (bsuite's {STOCHASTIC}), alt {sto_alt.text}. "
        f"A size counts when solved (bsuite rule) before 2^N + {BSUITE_FORGIVENESS:g} episodes and within the budget "
        f"(budget / N episodes, at most {BSUITE_NUM_EPISODES:,}; beyond bsuite's sweep, N > {BSUITE_MAX_SIZE}: the "
        f"run's own budget); score = fraction of the {len(sizes)} sizes of the sweep ({min(sizes)}..{max(sizes)}) that "
        "count, mean over seeds [per seed]; sizes not run count as failures."
    )
    growth = (
        "Growth: least-squares slope of log(median episodes to solve, bsuite rule) on log N over the sizes with a "
        "finite median."
    )
    lines = ["# DeepSea scaling (bsuite scoring)", "", textwrap.fill(intro, 116), "", textwrap.fill(growth, 116)]
    from_csv = [run for run in runs if run.from_results_csv]
    if from_csv:
        semantics = "the same as the others'" if every_episode else "not only the episodes bsuite logs, so never later"
        note = (
            f"{len(from_csv)} of {len(runs)} runs had no Monitor log and were read from results.csv: their solve times "
            "are the harness's (episodes_to_solve_0.9 / _0.8, < 0.9 / < 0.8 from episode 1), taken over every "
            f"episode ({semantics}); their mean depth before solved is unknown (-)."
        )
        unknown = [run for run in from_csv if run.unavailable]
        if unknown:
            note += (
                f" {len(unknown)} of them have a rule from a later episode whose solve needs the log (the harness's "
                f"solve is before it): {UNAVAILABLE}, counted as failures in the score (a lower bound)."
            )
        lines += ["", textwrap.fill(note, 116)]
    groups = _groups(runs)
    for variant in variants_of(runs):
        part = [run for run in runs if run.variant == variant]
        rule, alt = part[0].rule, part[0].alt_rule
        lines += ["", f"## Score: {variant} (bsuite rule {rule.text}; alt {alt.text})", ""]
        lines += [
            f"| algo | sizes run | runs | score (bsuite rule, {rule.threshold:g}) | alt ({alt.threshold:g}) "
            "| runs that count (bsuite rule) | growth N^k | wall-clock h (sum) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        lines += [_summary_row(algo, group, sizes) for algo, name, group in groups if name == variant]
    for algo, variant, part in groups:
        rule, alt = part[0].rule, part[0].alt_rule
        lines += ["", f"## {algo}: {variant}", ""]
        lines += [
            f"| N | seeds | episodes to solve, bsuite rule {rule.text} (median) | per seed (bsuite rule) "
            f"| per seed (alt {alt.text}) | counts | mean depth (all episodes) | mean depth before solved "
            "| treasure rate | first treasure, per seed | episodes run | wall-clock s per run | note |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for size in sorted({run.size for run in part}):
            at = sorted((run for run in part if run.size == size), key=lambda run: run.seed)
            lines.append(_size_row(size, at, sizes))
    return "\n".join(lines) + "\n"


#: (marker, line style) per variant in the plot, in :func:`variants_of` order
VARIANT_STYLES = (("o", "-"), ("s", "--"), ("D", ":"), ("v", "-."), ("P", (0, (5, 1))), ("X", (0, (1, 3))))
#: Candidate x ticks of the plot
X_TICKS = (10, 15, 20, 30, 40, 50, 60, 80, 100, 120, 150, 200)


def plot(runs: Sequence[Run], path: Path, title: str = "DeepSea: episodes to solve (bsuite rule)") -> Figure:
    """
    Log-log plot of episodes to solve (bsuite rule) against N per algorithm (colour) and variant (marker and line
    style), with the reference lines, and the mean depth before solving.

    :param runs: the runs
    :param path: the PNG to write
    :param title: title of the scaling panel
    :return: the (closed) figure
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_depth) = plt.subplots(1, 2, figsize=(12, 5), gridspec_kw=dict(width_ratios=[3, 2]))
    all_sizes = sorted({run.size for run in runs}) or [10]
    grid = np.geomspace(min(min(all_sizes), 10), max(max(all_sizes), BSUITE_MAX_SIZE), 100)
    colors = {algo: f"C{index}" for index, algo in enumerate(dict.fromkeys(run.algo for run in runs))}
    variants = variants_of(runs)
    styles = {variant: VARIANT_STYLES[index % len(VARIANT_STYLES)] for index, variant in enumerate(variants)}
    for algo, variant, part in _groups(runs):
        color, (marker, linestyle) = colors[algo], styles[variant]
        label = algo if len(variants) == 1 else f"{algo}, {variant}"
        solved = [(run.size, run.solved) for run in part if run.solved is not None]
        unsolved = [(run.size, run.episodes) for run in part if run.solved is None and run.known()]
        if solved:
            ax.scatter(*zip(*solved, strict=True), color=color, marker=marker, alpha=0.4, s=16)
        if unsolved:
            ax.scatter(*zip(*unsolved, strict=True), color=color, marker="^", facecolors="none", s=30)
        sizes = sorted({run.size for run in part})
        medians = [median_of([run for run in part if run.size == size]) for size in sizes]
        finite = [(size, value) for size, value in zip(sizes, medians, strict=True) if math.isfinite(value)]
        if finite:
            ax.plot(*zip(*finite, strict=True), color=color, marker=marker, linestyle=linestyle, label=f"{label} (median)")
        depth = [_nanmean([run.mean_depth_before_solved for run in part if run.size == size]) for size in sizes]
        if any(math.isfinite(value) for value in depth):
            ax_depth.plot(sizes, depth, color=color, marker=marker, linestyle=linestyle, label=label)
    for (label, coefficient, exponent), style in zip(REFERENCES, ("--", ":"), strict=True):
        ax.plot(grid, coefficient * grid**exponent, color="grey", linestyle=style, linewidth=1, label=label)
    ax.plot(grid, 2**grid + BSUITE_FORGIVENESS, color="black", linewidth=0.8, label="$2^N + 100$ (bsuite's limit)")
    ax.axhline(BSUITE_NUM_EPISODES, color="black", linestyle="-.", linewidth=0.8, label="10,000 episodes (bsuite)")
    for budget in sorted({run.budget_episodes for run in runs if run.beyond_bsuite}):
        ax.hlines(budget, BSUITE_MAX_SIZE, grid[-1], color="black", linestyle=(0, (1, 1)), linewidth=0.8)
        ax.text(grid[-1], budget * 1.15, f"budget {budget:,}", ha="right", va="bottom", fontsize=6.5)
    ax.scatter([], [], color="grey", marker="^", facecolors="none", label="not solved (at its last episode)")
    ax.set(xscale="log", yscale="log", xlabel="N (DeepSea size)", ylabel="episodes to solve", title=title)
    ax.set_ylim(1, 1e6)
    ticks = [size for size in X_TICKS if grid[0] <= size <= grid[-1] * 1.001]
    ax.set_xticks(ticks, [str(size) for size in ticks])
    ax.minorticks_off()
    if max(all_sizes) > BSUITE_MAX_SIZE:
        ax.axvspan(BSUITE_MAX_SIZE, grid[-1], color="grey", alpha=0.08, label="beyond bsuite's sweep (own budget)")
    ax.legend(fontsize=6.5, loc="upper left", ncol=2 if len(variants) > 1 else 1)
    ax.grid(True, which="both", alpha=0.3)
    ax_depth.axhline(1.0, color="grey", linestyle="--", label="uniform random (~1)")
    ax_depth.set(xlabel="N", ylabel="mean depth on the diagonal", title="per episode, before solving (bsuite rule)")
    ax_depth.legend(fontsize=7)
    ax_depth.grid(True, alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return fig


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
