"""
Comparison harness: BDQN, DQN and DDQN over environments and seeds, trained by the zoo's own training code.

Every run is one ``train.py`` process (:func:`sb3_bdqn.zoo.train_main`, i.e. rl-zoo3's ``train()``), launched as
``python -c "from sb3_bdqn.zoo import train_main; train_main()" --algo A --env E --seed S -n BUDGET -f STAGING
--eval-freq F --eval-episodes K [--conf-file CONF_DIR/A.yml] [zoo flags]``, so the runs use exactly the presets and
code path of ``python train.py``. The training process gets the folder that holds this package on its
``PYTHONPATH``, so a source checkout works without installing it.

Layout of ``OUT`` (the zoo's own, so that ``python -m rl_zoo3.plots.all_plots -f OUT/logs --algo A --env TAG``,
``plot_train`` and ``enjoy.py -f OUT/logs --exp-id K`` find the runs):

* ``OUT/logs/<algo>/<TAG>_<K>/``: one finished run, the zoo's run folder (``0.monitor.csv`` with the ``bad_episode``
  / ``treasure`` columns on DeepSea when the preset sets ``monitor_kwargs``, ``evaluations.npz``, the final and
  best models, ``<ENV>/config.yml``), the process's ``train.log`` and a ``result.json`` marker. ``TAG`` is the env
  id with ``/`` replaced by ``-`` and the env kwargs appended (``MinAtar-Breakout-v1``, ``DeepSea-v0_size10``);
  ``K = seed + 1`` (the zoo numbers runs from 1; ``--exp-id 0`` means "latest" to ``enjoy.py``).
* ``OUT/staging/<algo>/<TAG>_<K>/``: the ``-f`` folder of a run in progress; moved to ``OUT/logs`` when the process
  succeeds (a failed run stays there with its ``train.log``). A rerun skips the finished runs, resumes the paused ones
  and starts the others afresh.
* ``OUT/results.csv`` (one row per run, with the DeepSea scores) and ``OUT/summary.md`` (per environment, IQM over
  seeds with rliable's stratified-bootstrap 95% CIs: numbers the zoo's plotting scripts only draw). Rows of runs
  this sweep has no row for (earlier sweeps into the same folder) are kept.

Pausing (local backend): SIGTERM or SIGINT (Ctrl-C) to the harness starts no further run and pauses the running
ones at their next episode end (the training processes run ``--resumable``: :mod:`sb3_bdqn.zoo.resume`); their
staging folders keep the model and the replay buffer. A rerun of the same command resumes each from there, in a new
zoo run folder of its staging folder; when it finishes, the earlier parts' Monitor files (``part<i>.0.monitor.csv``,
which SB3's ``load_results`` and the zoo's plots read with the last part's ``0.monitor.csv``) and evaluations join
the finished run folder, and ``result.json`` sums the parts' wall clocks. A run longer than the time a machine is
held thus runs in parts. A second signal ends the harness at once (the training processes go on and pause).

Learning curves, bootstrap bands and rliable's aggregate plots come from the zoo's plotting scripts on ``OUT/logs``
(documentation: guide/rl_zoo, "Sweeps and plots"). ``--backend ray`` runs the training processes as Ray tasks (a local
Ray, or a cluster at ``--ray-address`` whose nodes share ``OUT``'s filesystem).

Example (DeepSea presets of ``benchmarks/hyperparams``, 3 seeds, 2 sizes)::

    python -m sb3_bdqn.zoo.benchmark --algos bdqn dqn ddqn --envs DeepSea-v0@size=10 DeepSea-v0@size=14 \\
        --seeds 0 1 2 -n 20000 28000 --conf-dir benchmarks/hyperparams --out benchmarks/results/deepsea

Everything after a lone ``--`` goes to the zoo unchanged (e.g. ``-- -params learning_starts:100``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import site
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from contextlib import contextmanager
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
    "mean_diagonal_depth",
    "stopped_early",
    "episodes_to_solve_bsuite",
)
#: Name of the marker a finished run leaves in its folder
MARKER = "result.json"
#: Code run in each training subprocess: the project's ``train.py`` entry point
TRAIN_CODE = "from sb3_bdqn.zoo import train_main; train_main()"
#: Ways to run the training processes
BACKENDS = ("local", "ray")
#: The folder that holds the ``sb3_bdqn`` package (a source checkout's root, or site-packages when installed)
PACKAGE_PARENT = Path(__file__).resolve().parents[2]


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
    :param out: the sweep's output folder
    """

    algo: str
    env: EnvSpec
    seed: int
    budget: int
    eval_freq: int
    eval_episodes: int
    conf_file: Path | None
    out: Path

    @property
    def name(self) -> str:
        """The run's folder name, ``<TAG>_<seed + 1>``: the zoo's ``<ENV>_<run id>`` pattern (ids start at 1)."""
        return f"{self.env.tag}_{self.seed + 1}"

    @property
    def run_dir(self) -> Path:
        """Folder of the finished run, ``OUT/logs/<algo>/<TAG>_<K>`` (the zoo's layout)."""
        return self.out / "logs" / self.algo / self.name

    @property
    def staging_dir(self) -> Path:
        """``-f`` folder (and working directory) of the training process; the zoo writes ``<algo>/<ENV>_1/`` there."""
        return self.out / "staging" / self.algo / self.name

    def command(self, num_threads: int, zoo_args: Sequence[str] = ()) -> list[str]:
        """
        :param num_threads: torch threads of the training process (``--num-threads``)
        :param zoo_args: extra zoo flags, appended as given
        :return: the training command line
        """
        cmd = [sys.executable, "-c", TRAIN_CODE, "--algo", self.algo, *self.env.zoo_args()]
        cmd += ["--seed", str(self.seed), "-n", str(self.budget), "-f", str(self.staging_dir)]
        cmd += ["--eval-freq", str(self.eval_freq), "--eval-episodes", str(self.eval_episodes)]
        cmd += ["--num-threads", str(num_threads), "--verbose", "0"]
        if self.conf_file is not None:
            cmd += ["--conf-file", str(self.conf_file)]
        return [*cmd, *zoo_args]

    @property
    def finished(self) -> bool:
        """Whether the run left its marker (a rerun skips it)."""
        return (self.run_dir / MARKER).is_file()

    def zoo_dirs(self) -> list[Path]:
        """:return: the zoo's run folders inside the staging folder (one per part of a paused run), oldest first"""
        folders = {path.parent for path in self.staging_dir.glob(f"{self.algo}/*/*.monitor.csv")}
        return sorted(folders, key=lambda folder: int(folder.name.rpartition("_")[2]))

    def zoo_dir(self) -> Path | None:
        """:return: the zoo's (latest) run folder inside the staging folder, None before it exists"""
        folders = self.zoo_dirs()
        return folders[-1] if folders else None

    def paused_model(self) -> Path | None:
        """:return: the model of a paused run (the zoo's ``<ENV>.zip`` beside ``paused.json``), None if not paused"""
        from sb3_bdqn.zoo.resume import PAUSED_FILE

        folder = self.zoo_dir()
        if folder is None or not (folder / PAUSED_FILE).is_file():
            return None
        model = folder / (folder.name.rpartition("_")[0] + ".zip")
        return model if model.is_file() else None

    def log_dir(self) -> Path | None:
        """:return: the folder with the run's logs: ``run_dir`` once finished, else the zoo's folder in staging"""
        return self.run_dir if self.finished else self.zoo_dir()


def preset_budget(algo: str, env_id: str, conf_file: Path | None) -> int:
    """
    The ``n_timesteps`` of the preset the zoo will use (the budget when ``-n`` is not given), from the section the
    zoo picks (:func:`sb3_bdqn.zoo.preset_section`: the env id, else ``atari`` for Atari ids, else ``default``).

    :param algo: algorithm
    :param env_id: gymnasium id
    :param conf_file: hyperparameter file, None for the project's / zoo's default one
    :return: the budget in environment steps
    """
    from sb3_bdqn.zoo import default_conf_file, preset_section

    if conf_file is None:
        conf_file = default_conf_file(algo, env_id)
    if conf_file is None:
        import rl_zoo3

        conf_file = Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"
        if not conf_file.is_file():
            raise ValueError(f"neither the project nor the zoo has presets for algo {algo!r} (no {conf_file.name})")
    with open(conf_file) as file:
        presets = yaml.safe_load(file) or {}
    section = preset_section(presets, env_id, source=conf_file)
    if "n_timesteps" not in section:
        raise ValueError(f"{conf_file} has no n_timesteps for {env_id}: pass -n")
    return int(float(section["n_timesteps"]))


# ----------------------------------------------------------------------------------------------------------------------
# Reading one run
# ----------------------------------------------------------------------------------------------------------------------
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
    Per-run numbers for ``results.csv`` from the run's logs (the Monitor files read by SB3's ``load_results``).

    :param run: a run (finished; or paused or failed: then what the parts in its staging folder hold)
    :return: a row of :data:`RESULT_COLUMNS` (wall clock and status excluded)
    """
    import pandas as pd
    from stable_baselines3.common.monitor import load_results

    from sb3_bdqn.envs.deep_sea_scoring import bad_episode_fraction, bsuite_solve_rule, episodes_to_solve

    log_dir = run.log_dir()
    row: dict[str, Any] = dict(
        algo=run.algo, env=run.env.label, env_id=run.env.env_id, env_kwargs=json.dumps(run.env.kwargs), seed=run.seed
    )
    row.update(budget=run.budget, run_dir=str(log_dir or run.staging_dir))
    if log_dir is None:
        return row
    # Every *monitor.csv, in wall-clock order: the finished run folder holds all parts', a paused run one folder per part
    parts = [log_dir] if run.finished else run.zoo_dirs()
    monitor = pd.concat([load_results(str(part)) for part in parts], ignore_index=True)
    returns = monitor["r"].to_numpy(dtype=np.float64)
    n_last = max(1, math.ceil(0.1 * len(returns)))
    row.update(timesteps=int(monitor["l"].sum()), episodes=len(returns))
    row["train_return_last10pct"] = float(returns[-n_last:].mean()) if len(returns) else math.nan
    _, eval_returns = load_evaluations(log_dir)
    if len(eval_returns):
        row.update(final_eval_mean=float(eval_returns[-1].mean()), final_eval_std=float(eval_returns[-1].std()))
    if "bad_episode" in monitor:
        bad = monitor["bad_episode"].to_numpy()
        row["episodes_to_solve_0.8"] = episodes_to_solve(bad, threshold=0.8)
        row["episodes_to_solve_0.9"] = episodes_to_solve(bad, threshold=0.9)
        row["bad_episode_fraction"] = float(bad_episode_fraction(bad)[-1]) if len(bad) else math.nan
        # bsuite's own rule for the variant: deep_sea (0.9 from episode 1) or deep_sea_stochastic and its ablations
        # (0.8 from episode 100), at the episodes bsuite logs
        kwargs = run.env.kwargs
        noise_default = kwargs.get("deterministic") is False  # the env's slip and reward_noise follow it when not given
        noisy = bool(kwargs.get("slip", noise_default)) or bool(kwargs.get("reward_noise", noise_default))
        rule = bsuite_solve_rule(deterministic=not noisy)
        row["episodes_to_solve_bsuite"] = episodes_to_solve(bad, logged_only=True, **rule)  # type: ignore[arg-type]
    if "treasure" in monitor:
        row["treasures"] = int(monitor["treasure"].sum())
    if "diagonal_depth" in monitor:  # DeepSea: steps on the diagonal per episode (uniform random play: ~1)
        row["mean_diagonal_depth"] = float(monitor["diagonal_depth"].mean()) if len(monitor) else math.nan
    # A callback (e.g. sb3_bdqn.envs.deep_sea_scoring.StopWhenDeepSeaSolved) ended training before the budget: the
    # run is finished all the same (the zoo saved it and exited 0)
    row["stopped_early"] = bool(row["timesteps"] < run.budget)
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


def subprocess_env(num_threads: int) -> dict[str, str]:
    """
    Environment of a training process: this one's, with ``num_threads`` OpenMP / MKL threads and, unless the package
    is installed in a site-packages folder, the folder that holds ``sb3_bdqn`` first on ``PYTHONPATH`` (the process
    runs in its run folder, where ``import sb3_bdqn`` would otherwise only work for an installed package).

    :param num_threads: threads per training process
    :return: the environment variables
    """
    env = {**os.environ, "OMP_NUM_THREADS": str(num_threads), "MKL_NUM_THREADS": str(num_threads)}
    pythonpath = source_pythonpath()
    if pythonpath is not None:
        env["PYTHONPATH"] = pythonpath
    return env


def source_pythonpath() -> str | None:
    """
    :return: ``PYTHONPATH`` with :data:`PACKAGE_PARENT` prepended, or None when the package lives in a site-packages
        folder (an installed package is importable anyway; putting site-packages on ``PYTHONPATH`` would move it
        before the standard library)
    """
    site_dirs = {Path(path).resolve() for path in [*site.getsitepackages(), site.getusersitepackages()]}
    if PACKAGE_PARENT in site_dirs:
        return None
    existing = os.environ.get("PYTHONPATH")
    return str(PACKAGE_PARENT) + (os.pathsep + existing if existing else "")


#: Set once the sweep is to pause (local backend: the first SIGTERM / SIGINT): no further run starts
_PAUSE = threading.Event()
#: Training processes running now, and the lock that orders their start against a pause
_RUNNING: set[subprocess.Popen] = set()
_RUNNING_LOCK = threading.Lock()
#: Wall clocks of the earlier parts of a paused run, in its staging folder
PARTS_FILE = "wall_clock_parts.json"


def execute(run: RunSpec, num_threads: int, zoo_args: Sequence[str]) -> dict[str, Any]:
    """
    Train one run (unless it is finished), resuming it if it was paused, and return its row. The same function runs
    in a Ray task for ``--backend ray``.

    Leftovers of an unfinished run that was not paused (crashed or killed before) are deleted first so that the zoo
    starts afresh. The process runs in the staging folder, its output goes to ``train.log``; when it succeeds, the zoo's
    run folder becomes ``run_dir`` (with the Monitor files and evaluations of the earlier parts of a paused run) and
    everything else of the staging folder (``train.log``, relative ``-tb`` folders...) moves into it.

    :param run: the run
    :param num_threads: torch threads (and ``OMP_NUM_THREADS``) of the training process
    :param zoo_args: extra zoo flags
    :return: the row of ``results.csv``
    """
    if run.finished:
        return finished_row(run, status="done (skipped)")
    if _PAUSE.is_set():
        return {**run_metrics(run), "status": "not started (sweep paused)"}
    paused = run.paused_model()
    if paused is None:
        for folder in (run.staging_dir, run.run_dir):
            if folder.exists():
                shutil.rmtree(folder)
        run.staging_dir.mkdir(parents=True)
    elif run.run_dir.exists():
        shutil.rmtree(run.run_dir)
    resume = ["-i", str(paused)] if paused is not None else []
    command = run.command(num_threads, ["--resumable", *resume, *zoo_args])
    parts_path = run.staging_dir / PARTS_FILE
    parts: list[float] = json.loads(parts_path.read_text()) if paused is not None and parts_path.is_file() else []
    start = time.perf_counter()
    log_path = run.staging_dir / "train.log"
    with open(log_path, "a" if paused is not None else "w") as log:
        log.write(" ".join(command) + "\n")
        log.flush()
        returncode = _train(command, log, subprocess_env(num_threads), run.staging_dir)
    parts.append(time.perf_counter() - start)
    zoo_dir = run.zoo_dir()
    if returncode != 0 or zoo_dir is None:
        if paused is not None:  # the paused part stays the latest: a rerun resumes it again
            parts_so_far = run.zoo_dirs()
            for folder in parts_so_far[parts_so_far.index(paused.parent) + 1 :]:
                shutil.rmtree(folder)
        row = {**run_metrics(run), "wall_clock_s": sum(parts)}
        row["status"] = f"failed (exit {returncode}, see {log_path})"
        return row
    if run.paused_model() is not None:
        from sb3_bdqn.zoo.resume import REPLAY_BUFFER_FILE

        parts_path.write_text(json.dumps(parts))
        for part in run.zoo_dirs()[:-1]:  # superseded by the new pause's (GBs each for large observations)
            (part / REPLAY_BUFFER_FILE).unlink(missing_ok=True)
        return {**run_metrics(run), "wall_clock_s": sum(parts), "status": "paused (rerun to resume)"}
    parts_path.unlink(missing_ok=True)
    _join_parts(run.zoo_dirs())
    run.run_dir.parent.mkdir(parents=True, exist_ok=True)
    zoo_dir.rename(run.run_dir)
    for item in run.staging_dir.iterdir():
        if item.name != run.algo or any(item.iterdir()):  # the zoo's emptied <algo>/ folder stays behind
            item.rename(run.run_dir / item.name)
    shutil.rmtree(run.staging_dir)
    # The scheduling priority the training process ran at (a Ray worker's niceness is inherited): timings need it
    marker = dict(wall_clock_s=sum(parts), niceness=os.nice(0), command=command, parts=len(parts))
    (run.run_dir / MARKER).write_text(json.dumps(marker, indent=2))
    return {**run_metrics(run), "wall_clock_s": sum(parts), "status": "done"}


def _train(command: list[str], log: Any, env: dict[str, str], cwd: Path) -> int:
    """
    Run one training process to its end and return its exit status. It runs in a session of its own, so that a
    Ctrl-C in the terminal reaches the harness only, which then pauses it (:func:`_request_pause`).
    """
    with _RUNNING_LOCK:
        process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=cwd, start_new_session=True)
        _RUNNING.add(process)
        if _PAUSE.is_set():  # the pause came between the check in execute() and the start
            process.send_signal(signal.SIGTERM)
    try:
        return process.wait()
    finally:
        with _RUNNING_LOCK:
            _RUNNING.discard(process)


def _request_pause(signum: int, frame: Any) -> None:
    """Signal handler of a local sweep: start no further run, pause the running ones; a second signal ends the harness."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    print(f"\n{signal.Signals(signum).name}: pausing the running runs at their next episode end", file=sys.stderr)
    with _RUNNING_LOCK:
        _PAUSE.set()
        for process in _RUNNING:
            process.send_signal(signal.SIGTERM)


def _join_parts(parts: Sequence[Path]) -> None:
    """
    Put what the earlier parts of a resumed run logged into its last part's folder, and delete them (their models
    and replay buffers are superseded): their Monitor files as ``part<i>.<name>``, their evaluations before the last
    part's in ``evaluations.npz``.

    :param parts: the zoo's run folders of the run, oldest first (one for a run that never paused)
    """
    *earlier, last = parts
    if not earlier:
        return
    evaluations: list[dict[str, np.ndarray]] = []
    for index, part in enumerate(earlier, start=1):
        for monitor in part.glob("*monitor.csv"):
            monitor.rename(last / f"part{index}.{monitor.name}")
        if (part / "evaluations.npz").is_file():
            with np.load(part / "evaluations.npz") as data:
                evaluations.append(dict(data))
    if (last / "evaluations.npz").is_file() and evaluations:
        with np.load(last / "evaluations.npz") as data:
            evaluations.append(dict(data))
        keys = set.intersection(*(set(part) for part in evaluations))
        joined: dict[str, Any] = {key: np.concatenate([part[key] for part in evaluations]) for key in keys}
        np.savez(last / "evaluations.npz", **joined)
    for part in earlier:
        shutil.rmtree(part)


# ----------------------------------------------------------------------------------------------------------------------
# Backends
# ----------------------------------------------------------------------------------------------------------------------
def run_local(
    runs: Sequence[RunSpec], num_threads: int, zoo_args: Sequence[str], jobs: int, on_row: Callable[[int, dict], None]
) -> None:
    """
    Run the training processes on this machine, ``jobs`` at a time.

    :param runs: the runs
    :param num_threads: torch threads per process
    :param zoo_args: extra zoo flags
    :param jobs: processes at a time
    :param on_row: called with (index in ``runs``, row) as each run ends
    """
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(execute, run, num_threads, zoo_args): index for index, run in enumerate(runs)}
        for future in as_completed(futures):
            on_row(futures[future], future.result())


def run_ray(
    runs: Sequence[RunSpec],
    num_threads: int,
    zoo_args: Sequence[str],
    on_row: Callable[[int, dict], None],
    address: str | None = None,
    num_cpus: int | None = None,
) -> None:
    """
    Run the training processes as Ray tasks: each task calls :func:`execute`, i.e. runs one training process exactly
    as the local backend does (same command, same folders, same resume), and reserves ``num_threads`` CPUs.

    :param runs: the runs
    :param num_threads: torch threads per process (= CPUs per task)
    :param zoo_args: extra zoo flags
    :param on_row: called with (index in ``runs``, row) as each run ends
    :param address: a running Ray cluster (``ray.init(address)``; its nodes need this package installed and ``OUT``
        on a shared filesystem); None starts a local Ray, whose workers also find a source checkout
    :param num_cpus: CPUs of the local Ray (ignored with ``address``)
    """
    try:
        import ray
    except ImportError as error:
        raise SystemExit(f"--backend ray needs Ray: pip install 'sb3-bdqn[ray]' ({error})") from error

    if address is not None:
        ray.init(address=address, log_to_driver=False)
    else:
        # The local workers import sb3_bdqn to run `execute`: give them this checkout when it is not installed
        pythonpath = source_pythonpath()
        runtime_env = {"env_vars": {"PYTHONPATH": pythonpath}} if pythonpath is not None else None
        # Ray starts its workers at niceness 15 (its `worker_niceness`), and the training process inherits it: next to
        # any busy process at niceness 0 it then gets a few percent of a core. The raylet reads the setting from its
        # environment when ray.init starts it; a value set by the user is kept.
        with _environment(RAY_worker_niceness=os.environ.get("RAY_worker_niceness", "0")):
            ray.init(num_cpus=num_cpus, runtime_env=runtime_env, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=num_threads, max_retries=0)(execute)
        pending = {task.remote(run, num_threads, list(zoo_args)): index for index, run in enumerate(runs)}
        while pending:
            [ready], _ = ray.wait(list(pending), num_returns=1)
            index = pending.pop(ready)
            try:
                row = ray.get(ready)
            except Exception as error:  # a worker or node died: report the run as failed, keep the sweep going
                row = {**run_metrics(runs[index]), "status": f"failed (ray: {type(error).__name__}: {error})"[:300]}
            on_row(index, row)
    finally:
        ray.shutdown()


@contextmanager
def _environment(**variables: str) -> Iterator[None]:
    """Set environment variables for the duration of the block, then restore the previous values."""
    previous = {name: os.environ.get(name) for name in variables}
    os.environ.update(variables)
    try:
        yield
    finally:
        for name, value in previous.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


# ----------------------------------------------------------------------------------------------------------------------
# Summary (rliable)
# ----------------------------------------------------------------------------------------------------------------------
def interval_estimates(
    scores: dict[str, np.ndarray], aggregate: Callable[[np.ndarray], np.ndarray], reps: int
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """
    ``rliable.library.get_interval_estimates`` (stratified bootstrap, 95% CIs), seeded: the same scores give the
    same intervals.

    :param scores: ``{algo: (n_runs, n_tasks) scores}``
    :param aggregate: ``(n_runs, n_tasks) -> 1-d array`` of aggregates (e.g. ``rliable.metrics.aggregate_iqm``)
    :param reps: bootstrap resamples
    :return: rliable's ``(points, intervals)``: ``{algo: (k,)}`` and ``{algo: (2, k)}`` (lower, upper)
    """
    from rliable import library as rly

    # rliable's StratifiedBootstrap draws its resampling indices from NumPy's global RNG (np.random.choice) and
    # ignores random_state: seed the global RNG for the call and restore it afterwards.
    global_state = np.random.get_state()
    np.random.seed(0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return rly.get_interval_estimates(scores, aggregate, reps=reps, random_state=np.random.RandomState(0))
    finally:
        np.random.set_state(global_state)


def iqm_with_ci(scores: dict[str, np.ndarray], reps: int) -> dict[str, tuple[float, float, float]]:
    """
    IQM and its stratified-bootstrap 95% CI (:func:`interval_estimates` of ``rliable.metrics.aggregate_iqm``).

    :param scores: ``{algo: (n_runs, n_tasks) scores}``
    :param reps: bootstrap resamples (seeded: the summary is reproducible)
    :return: ``{algo: (iqm, ci_low, ci_high)}``
    """
    from rliable import metrics

    def aggregate(matrix: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(matrix)])

    points, intervals = interval_estimates(scores, aggregate, reps)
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
    return and of the last-10% training return, and the DeepSea scores.

    These are the numbers the zoo's plotting scripts do not print: ``plot_from_file --rliable`` draws rliable's
    IQM / CIs (and aggregates across environments) as figures only, and ``all_plots``' table gives the mean and
    standard error of the last evaluation.

    :param rows: rows of ``results.csv`` (finished runs)
    :param envs: the environments, in sweep order
    :param path: output file
    :param reps: bootstrap resamples
    """
    import pandas as pd

    data = pd.DataFrame([row for row in rows if str(row.get("status", "")).startswith("done")], columns=RESULT_COLUMNS)
    lines = ["# Benchmark summary", ""]
    lines += [f"{len(data)} finished runs. IQM = interquartile mean over seeds; [a, b] = 95% stratified-bootstrap CI"]
    lines += [f"(rliable, {reps} resamples). Training return: mean over the last 10% of training episodes."]
    lines += ["Curves and aggregate plots: the zoo's plotting scripts on logs/ (docs: guide/rl_zoo, Sweeps and plots).", ""]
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
            header += [
                "episodes to solve, bsuite's rule for the variant (median, solved)",
                "@0.8 from episode 1",
                "@0.9 from episode 1",
                "bad-episode fraction (mean)",
            ]
        lines += [f"## {env.label}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for algo in algos:
            part = table[table["algo"] == algo]
            cells = [algo, str(len(part)), _fmt(int(part["budget"].max()))]
            for column, _ in metrics:
                point, low, high = estimates[column].get(algo, (math.nan, math.nan, math.nan))
                cells.append(f"{_fmt(point)} [{_fmt(low)}, {_fmt(high)}]")
            cells.append(_fmt(float(part["wall_clock_s"].median()), 3))
            if deep_sea:
                for column in ("episodes_to_solve_bsuite", "episodes_to_solve_0.8", "episodes_to_solve_0.9"):
                    solved = part[column]
                    values = [None if pd.isna(value) else value for value in solved]
                    cells.append(f"{_median_episodes(values)} ({int(solved.notna().sum())}/{len(part)})")
                cells.append(_fmt(float(part["bad_episode_fraction"].mean())))
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    path.write_text("\n".join(lines) + "\n")


def _scores(table: Any, algo: str, column: str) -> np.ndarray:
    values = table.loc[table["algo"] == algo, column].dropna().to_numpy(dtype=np.float64)
    return values.reshape(-1, 1)


def earlier_rows(path: Path, rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """
    The rows of the folder's existing ``results.csv`` that this sweep does not replace: those of runs it has no row
    for (an earlier sweep into the same folder, over other environments, seeds or algorithms), kept as they are, even
    where their logs are no longer there. A file that cannot be read is warned about and nothing of it is kept.

    :param path: the folder's ``results.csv`` (may not exist)
    :param rows: this sweep's rows
    :return: the kept rows, in their order
    """
    if not path.is_file():
        return []
    import pandas as pd

    try:
        table = pd.read_csv(path, float_precision="round_trip").astype(object)  # rows kept exactly as written
        kept = table.where(table.notna(), None).to_dict("records")
        replaced = {(row["algo"], row["env"], int(row["seed"])) for row in rows}
        kept = [row for row in kept if (row["algo"], row["env"], int(row["seed"])) not in replaced]
        for row in kept:
            EnvSpec.parse(row["env"])
    except (ValueError, TypeError, KeyError, pd.errors.ParserError) as error:  # EmptyDataError is a ValueError
        warnings.warn(f"{path} is not kept: it cannot be read as a results table ({error!r})", stacklevel=2)
        return []
    budgets = {(row["algo"], row["env"]): row["budget"] for row in rows}
    for row in kept:
        budget = budgets.get((row["algo"], row["env"]))
        if budget is not None and row["budget"] is not None and int(row["budget"]) != int(budget):
            warnings.warn(
                f"results.csv keeps {row['algo']} {row['env']} seed {row['seed']} with budget {row['budget']} beside "
                f"this sweep's budget {budget}: summary.md pools them",
                stacklevel=2,
            )
    return kept


def write_csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """
    :param rows: per-run rows
    :param path: output CSV with :data:`RESULT_COLUMNS`
    """
    import pandas as pd

    staged = path.with_name(path.name + ".tmp")
    pd.DataFrame(list(rows), columns=RESULT_COLUMNS).to_csv(staged, index=False)
    os.replace(staged, path)  # a reader (or a crash) never sees a half-written table


# ----------------------------------------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------------------------------------
def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _seed(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"seeds must be >= 0 (the zoo's --seed), got {text}")
    return value


def make_parser() -> argparse.ArgumentParser:
    """:return: the harness's argument parser"""
    parser = argparse.ArgumentParser(
        prog="python -m sb3_bdqn.zoo.benchmark",
        description="Train {algos} x {envs} x {seeds} with the zoo (train.py) and summarise. "
        "Arguments after a lone '--' are passed to the zoo.",
    )
    parser.add_argument("--algos", nargs="+", default=["bdqn", "dqn", "ddqn"], help="algorithms (zoo names)")
    parser.add_argument(
        "--envs", nargs="+", default=["CartPole-v1"], help="environments, ID or ID@key=value,... (e.g. DeepSea-v0@size=10)"
    )
    parser.add_argument("--seeds", nargs="+", type=_seed, default=[0, 1, 2])
    parser.add_argument("-n", "--n-timesteps", nargs="+", type=int, default=None, help="budget: one value or one per env")
    parser.add_argument("--eval-freq", type=int, default=None, help="evaluation period in steps (default: budget / 10)")
    parser.add_argument("--eval-episodes", type=int, default=5)
    parser.add_argument(
        "--conf-dir", type=Path, default=None, help="folder with {algo}.yml presets (default: those of train.py)"
    )
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results"), help="output folder")
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="where the training processes run: 'local' (this machine, --jobs at a time) or 'ray' (Ray tasks)",
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        help="with --backend ray: address of a running Ray cluster (default: start a local Ray with --jobs x "
        "--num-threads CPUs)",
    )
    parser.add_argument(
        "--jobs", type=_positive_int, default=1, help="training processes at a time (local backend and local Ray)"
    )
    parser.add_argument("--num-threads", type=_positive_int, default=1, help="torch threads per training process")
    parser.add_argument("--bootstrap-reps", type=_positive_int, default=2000, help="bootstrap resamples of the summary")
    parser.add_argument("--analyze-only", action="store_true", help="do not train: summarise the finished runs")
    return parser


def plan(args: argparse.Namespace) -> list[RunSpec]:
    """
    The runs of the sweep, ordered by environment, then seed, then algorithm (so a stopped sweep has whole seeds).

    :param args: parsed arguments
    :return: the runs
    :raises ValueError: for arguments that do not fit together, naming the argument
    """
    envs = [EnvSpec.parse(text) for text in args.envs]
    budgets = args.n_timesteps
    if budgets is not None and len(budgets) not in (1, len(envs)):
        raise ValueError(f"-n takes one value or one per env ({len(envs)}), got {len(budgets)}")
    out = args.out.resolve()
    runs = []
    for index, env in enumerate(envs):
        for seed in args.seeds:
            for algo in args.algos:
                conf_file = None
                if args.conf_dir is not None:
                    candidate = args.conf_dir / f"{algo}.yml"
                    if not candidate.is_file():
                        raise ValueError(f"--conf-dir {args.conf_dir} has no {algo}.yml")
                    conf_file = candidate.resolve()
                if budgets is None:
                    try:
                        budget = preset_budget(algo, env.env_id, conf_file)
                    except ValueError as error:
                        raise ValueError(f"--algos {algo} / --envs {env.label}: {error}") from error
                else:
                    budget = budgets[0] if len(budgets) == 1 else budgets[index]
                eval_freq = args.eval_freq if args.eval_freq is not None else max(1, budget // 10)
                runs.append(RunSpec(algo, env, seed, budget, eval_freq, args.eval_episodes, conf_file, out))
    return runs


def main(argv: Sequence[str] | None = None) -> int:
    """
    Run the sweep, then write ``results.csv`` and ``summary.md`` in ``--out``.

    :param argv: arguments (default ``sys.argv[1:]``); those after a lone ``--`` go to the zoo
    :return: exit status (1 when a run failed, was paused or did not start)
    """
    from tqdm import tqdm

    argv = list(sys.argv[1:] if argv is None else argv)
    zoo_args: list[str] = []
    if "--" in argv:
        split = argv.index("--")
        argv, zoo_args = argv[:split], argv[split + 1 :]
    parser = make_parser()
    args = parser.parse_args(argv)
    if args.ray_address is not None and args.backend != "ray":
        parser.error(f"--ray-address needs --backend ray (got --backend {args.backend})")
    try:
        runs = plan(args)
    except ValueError as error:
        parser.error(str(error))
    args.out.mkdir(parents=True, exist_ok=True)
    envs = list(dict.fromkeys(run.env for run in runs))

    rows: list[dict[str, Any]]
    if args.analyze_only:
        rows = [finished_row(run) for run in runs if run.finished]
    else:
        n_skip = sum(run.finished for run in runs)
        finished: dict[int, dict[str, Any]] = {}
        with tqdm(total=len(runs), desc=f"sweep ({n_skip} finished before)", unit="run") as progress:

            def on_row(index: int, row: dict[str, Any]) -> None:
                finished[index] = row
                run = runs[index]
                progress.set_postfix_str(f"{run.algo} {run.env.label} seed {run.seed}: {row['status'][:20]}")
                progress.update()

            if args.backend == "ray":
                run_ray(runs, args.num_threads, zoo_args, on_row, args.ray_address, args.jobs * args.num_threads)
            else:
                _PAUSE.clear()
                handlers = {signum: signal.signal(signum, _request_pause) for signum in (signal.SIGTERM, signal.SIGINT)}
                try:
                    run_local(runs, args.num_threads, zoo_args, args.jobs, on_row)
                finally:
                    for signum, handler in handlers.items():
                        signal.signal(signum, handler)
        rows = [finished[index] for index in range(len(runs))]  # in plan order

    earlier = earlier_rows(args.out / "results.csv", rows)
    if earlier:
        print(f"results.csv keeps {len(earlier)} rows of runs outside this sweep")
        labels = {env.label: env for env in [*(EnvSpec.parse(row["env"]) for row in earlier), *envs]}
        envs = list(labels.values())
    write_csv(earlier + rows, args.out / "results.csv")
    write_summary(earlier + rows, envs, args.out / "summary.md", args.bootstrap_reps)
    unfinished = [row for row in rows if not str(row.get("status", "")).startswith("done")]  # this sweep's runs
    for row in unfinished:
        print(f"{row['algo']} {row['env']} seed {row['seed']}: {row['status']}", file=sys.stderr)
    print(f"wrote {args.out / 'results.csv'} and {args.out / 'summary.md'}; runs in {args.out / 'logs'}")
    if _PAUSE.is_set():
        print("sweep paused: the same command resumes it", file=sys.stderr)
    return 1 if unfinished else 0


if __name__ == "__main__":
    sys.exit(main())
