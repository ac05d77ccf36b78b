"""The comparison harness (sb3_bdqn.zoo.benchmark) end to end on miniature sweeps (DeepSea size 5, 300 steps per run)."""

from __future__ import annotations

import json
import os
import pickle
import runpy
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

pytest.importorskip("rl_zoo3")
pytest.importorskip("rliable")
pytest.importorskip("matplotlib")

from sb3_bdqn.zoo import benchmark

ROOT = Path(__file__).resolve().parent.parent
CONF_DIR = str(ROOT / "benchmarks" / "hyperparams")
ZOO_OVERRIDES = ["--", "-params", "learning_starts:100", "target_update_interval:50"]

# A `sitecustomize` that removes the editable install's import hook: child processes then see a source checkout
# without `pip install` (sb3_bdqn importable only through PYTHONPATH), as in a fresh clone.
HIDE_INSTALL = """
import sys
sys.meta_path[:] = [f for f in sys.meta_path if not getattr(f, "__module__", "").startswith("__editable__")]
sys.path[:] = [p for p in sys.path if "__editable__" not in p]
"""


def sweep_args(out: Path, algos: list[str], seeds: list[int], *extra: str) -> list[str]:
    args = ["--algos", *algos, "--envs", "DeepSea-v0@size=5", "--seeds", *map(str, seeds), "-n", "300"]
    args += ["--eval-freq", "100", "--eval-episodes", "2", "--conf-dir", CONF_DIR, "--out", str(out)]
    return [*args, "--bootstrap-reps", "100", *extra, *ZOO_OVERRIDES]


def hide_install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    folder = tmp_path / "no_install"
    folder.mkdir()
    (folder / "sitecustomize.py").write_text(HIDE_INSTALL)
    monkeypatch.setenv("PYTHONPATH", str(folder))
    probe = subprocess.run([sys.executable, "-c", "import sb3_bdqn"], cwd=tmp_path, capture_output=True, env=os.environ)
    assert probe.returncode != 0  # the simulation works: outside the checkout, sb3_bdqn is not importable


def zoo_plot(module: str, *args: str, cwd: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``python -m rl_zoo3.plots.<module> ARGS`` in this process (saves an interpreter start), headless."""
    import matplotlib

    matplotlib.use("Agg")  # plt.show() is then a no-op
    import matplotlib.pyplot as plt

    monkeypatch.chdir(cwd)
    monkeypatch.setattr(sys, "argv", [module, *args])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "FigureCanvasAgg is non-interactive", rliable's normalisation notice
        runpy.run_module(f"rl_zoo3.plots.{module}", run_name="__main__")
    plt.close("all")


def test_env_spec_parsing() -> None:
    spec = benchmark.EnvSpec.parse("DeepSea-v0@size=10,deterministic=false")
    assert spec.env_id == "DeepSea-v0"
    assert spec.kwargs == {"size": 10, "deterministic": False}
    assert spec.label == "DeepSea-v0@size=10,deterministic=False"
    assert spec.tag == "DeepSea-v0_size10_deterministicFalse"
    assert spec.zoo_args() == ["--env", "DeepSea-v0", "--env-kwargs", "size:10", "deterministic:False"]
    assert benchmark.EnvSpec.parse("MinAtar/Breakout-v1").tag == "MinAtar-Breakout-v1"


def test_preset_budget_uses_the_zoos_sections() -> None:
    # env id section, else `atari` for Atari ids (the zoo's ExperimentManager.is_atari), else `default`
    with open(ROOT / "hyperparams" / "bdqn.yml") as file:
        cartpole_budget = int(float(yaml.safe_load(file)["CartPole-v1"]["n_timesteps"]))
    assert cartpole_budget != 1_000_000  # differs from the `default` section's, so the check can fail
    assert benchmark.preset_budget("bdqn", "CartPole-v1", None) == cartpole_budget
    assert benchmark.preset_budget("bdqn", "PongNoFrameskip-v4", None) == 10_000_000
    assert benchmark.preset_budget("dqn", "PongNoFrameskip-v4", None) == 10_000_000  # the zoo's dqn.yml
    assert benchmark.preset_budget("bdqn", "MountainCar-v0", None) == 1_000_000
    assert benchmark.preset_budget("dqn", "MinAtar/Breakout-v1", None) == 100_000  # the project's dqn.yml
    with pytest.raises(ValueError, match="no 'default' section"):
        benchmark.preset_budget("bdqn", "CartPole-v1", ROOT / "benchmarks" / "hyperparams" / "bdqn.yml")
    with pytest.raises(ValueError, match="not registered"):
        benchmark.preset_budget("bdqn", "NoSuchEnv-v0", None)


def test_miniature_sweep_from_a_source_checkout_and_zoo_plots(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    hide_install(tmp_path, monkeypatch)
    out = tmp_path / "bench"
    args = sweep_args(out, ["bdqn", "dqn"], [0, 1], "--jobs", "2")
    assert benchmark.main(args) == 0

    results = pd.read_csv(out / "results.csv")
    assert sorted(results["algo"]) == ["bdqn", "bdqn", "dqn", "dqn"]
    assert set(results["env"]) == {"DeepSea-v0@size=5"}
    assert results["status"].eq("done").all()
    assert (results["budget"] == 300).all()
    assert (results["timesteps"] == 300).all()  # 60 episodes of 5 steps, all in the Monitor log
    assert (results["episodes"] == 60).all()
    assert results["final_eval_mean"].notna().all()
    # DeepSea columns from the Monitor's info_keywords (monitor_kwargs of the presets)
    assert results["bad_episode_fraction"].between(0, 1).all()
    assert results["treasures"].notna().all()
    # The zoo's layout: OUT/logs/<algo>/<TAG>_<seed + 1>/, with the zoo's files, the log and the marker
    expected = {out.resolve() / "logs" / algo / f"DeepSea-v0_size5_{seed + 1}" for algo in ("bdqn", "dqn") for seed in (0, 1)}
    assert {Path(path) for path in results["run_dir"]} == expected
    for run_dir in expected:
        monitor = pd.read_csv(run_dir / "0.monitor.csv", skiprows=1)
        assert {"bad_episode", "treasure"} <= set(monitor.columns)
        for name in ("evaluations.npz", "DeepSea-v0.zip", "DeepSea-v0/config.yml", "train.log", benchmark.MARKER):
            assert (run_dir / name).is_file(), name
    assert not (out / "staging").exists() or not any((out / "staging").rglob("*.csv"))
    summary = (out / "summary.md").read_text()
    assert "## DeepSea-v0@size=5" in summary
    assert "| bdqn | 2 | 300 |" in summary and "| dqn | 2 | 300 |" in summary
    assert "episodes to solve, bsuite's rule for the variant" in summary and "@0.8 from episode 1" in summary

    # The zoo's plotting scripts find the runs (docs/guide/rl_zoo.md, "Sweeps and plots")
    zoo_plot("all_plots", "-a", "bdqn", "dqn", "-e", "DeepSea-v0_size5", "-f", "logs", "--no-display", "-o", "plots",
             "--no-million", cwd=out, monkeypatch=monkeypatch)  # fmt: skip
    table = capsys.readouterr().out
    assert "BDQN" in table and "DQN" in table and "DeepSea-v0_size5" in table
    with open(out / "plots.pkl", "rb") as file:
        curves = pickle.load(file)["DeepSea-v0_size5"]
    for algo in ("BDQN", "DQN"):
        assert len(curves[f"{algo}-logs"]["last_evals"]) == 2  # both seeds
        np.testing.assert_array_equal(curves[f"{algo}-logs"]["timesteps"], [100, 200, 300])
    zoo_plot("plot_from_file", "-i", "plots", "--rliable", "--iqm", "--versus", "-o", "final.png", "--format", "png",
             "--no-million", cwd=out, monkeypatch=monkeypatch)  # fmt: skip
    assert (out / "final.png").stat().st_size > 1000

    # A rerun skips the finished runs (and keeps their logs)
    monitor_files = sorted(out.glob("logs/*/*/0.monitor.csv"))
    assert len(monitor_files) == 4
    mtimes = [path.stat().st_mtime_ns for path in monitor_files]
    assert benchmark.main(args) == 0
    rerun = pd.read_csv(out / "results.csv")
    assert rerun["status"].eq("done (skipped)").all()
    assert [path.stat().st_mtime_ns for path in monitor_files] == mtimes
    pd.testing.assert_series_equal(rerun["wall_clock_s"], results["wall_clock_s"])


def earlier_row(**values: object) -> dict[str, object]:
    row: dict[str, object] = dict.fromkeys(benchmark.RESULT_COLUMNS)
    row.update(algo="dqn", env="CartPole-v1", env_id="CartPole-v1", env_kwargs="{}", seed=4, budget=1000)
    row.update(final_eval_mean=9.5, train_return_last10pct=9.231735159817351, wall_clock_s=3.0, status="done")
    row.update(run_dir="gone", **values)
    return row


def test_a_sweep_adds_to_the_folders_results(tmp_path: Path) -> None:
    """
    Rows of runs the sweep has no row for (earlier sweeps into the folder) stay in results.csv and summary.md, even
    failed ones, which do not make this sweep fail; a row of this sweep replaces the earlier row of its run.
    """
    out = tmp_path / "bench"
    out.mkdir()
    deep_sea = dict(env="DeepSea-v0@size=5", env_id="DeepSea-v0", seed=0, budget=300)
    earlier = [earlier_row(), earlier_row(seed=5, status="failed (exit 1)"), earlier_row(**deep_sea, final_eval_mean=-7.0)]
    benchmark.write_csv(earlier, out / "results.csv")
    sweep = ["--algos", "dqn", "--envs", "DeepSea-v0@size=5", "--seeds", "0", "-n", "300", "--eval-freq", "100"]
    sweep += ["--eval-episodes", "1", "--out", str(out)]
    # --analyze-only, no finished run: nothing replaces the earlier rows, and their failure is not this sweep's
    assert benchmark.main([*sweep, "--analyze-only"]) == 0
    results = pd.read_csv(out / "results.csv")
    assert results[["env", "seed", "final_eval_mean"]].values.tolist() == [
        ["CartPole-v1", 4, 9.5], ["CartPole-v1", 5, 9.5], ["DeepSea-v0@size=5", 0, -7.0]
    ]  # fmt: skip
    assert (out / "results.csv").read_text().count(",9.231735159817351,") == 3  # kept digit for digit
    summary = (out / "summary.md").read_text()
    assert "## CartPole-v1" in summary and "| dqn | 1 | 1000 | 9.5 [9.5, 9.5]" in summary
    # the run itself replaces its earlier row
    assert benchmark.main(sweep) == 0
    results = pd.read_csv(out / "results.csv")
    assert results[["env", "seed"]].values.tolist() == [["CartPole-v1", 4], ["CartPole-v1", 5], ["DeepSea-v0@size=5", 0]]
    assert results["final_eval_mean"].iloc[2] != -7.0 and results["status"].iloc[2] == "done"


def test_earlier_rows_warn_about_pooled_budgets_and_unreadable_tables(tmp_path: Path) -> None:
    path = tmp_path / "results.csv"
    benchmark.write_csv([earlier_row(seed=1, budget=500)], path)
    with pytest.warns(UserWarning, match="budget 500 beside this sweep's budget 1000"):
        assert len(benchmark.earlier_rows(path, [earlier_row(seed=0)])) == 1
    for text in ("", "a,b\n1,2\n", "algo,env,seed\ndqn,CartPole-v1,\n"):
        path.write_text(text)
        with pytest.warns(UserWarning, match="is not kept"):
            assert benchmark.earlier_rows(path, []) == []


@pytest.mark.parametrize(
    "bad",
    [["--jobs", "0"], ["--seeds", "-1"], ["--backend", "slurm"], ["--ray-address", "x"], ["--envs", "NoSuchEnv-v0"],
     ["--algos", "nosuchalgo"], ["-n", "1", "2"]],
)  # fmt: skip
def test_bad_arguments_name_the_parameter(bad: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        benchmark.main(["--algos", "dqn", "--envs", "DeepSea-v0", *bad])
    error = capsys.readouterr().err
    assert bad[0] in error
    if bad[0] == "--backend":
        assert "local" in error and "ray" in error


def test_ray_backend_matches_local_and_resumes(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    local, remote = tmp_path / "local", tmp_path / "ray"
    assert benchmark.main(sweep_args(local, ["dqn"], [0])) == 0
    seed_0, seed_1 = benchmark.plan(benchmark.make_parser().parse_args(sweep_args(remote, ["dqn"], [0, 1])[:-4]))
    # seed 0: leftovers of an interrupted run (trained again from scratch); seed 1: a finished run (skipped)
    (seed_0.staging_dir / "dqn" / "DeepSea-v0_1").mkdir(parents=True)
    seed_0.run_dir.mkdir(parents=True)
    (seed_0.run_dir / "0.monitor.csv").write_text("stale")
    shutil.copytree(local / "logs" / "dqn" / "DeepSea-v0_size5_1", seed_1.run_dir)
    mtime = (seed_1.run_dir / "0.monitor.csv").stat().st_mtime_ns
    # a local Ray with 1 CPU (--jobs 1 x --num-threads 1); each task runs execute(), the local backend's function
    assert benchmark.main(sweep_args(remote, ["dqn"], [0, 1], "--backend", "ray")) == 0
    on_ray, on_local = pd.read_csv(remote / "results.csv"), pd.read_csv(local / "results.csv")
    assert list(on_ray["status"]) == ["done", "done (skipped)"]
    assert seed_0.finished and not seed_0.staging_dir.exists()
    assert (seed_1.run_dir / "0.monitor.csv").stat().st_mtime_ns == mtime
    # The Ray task's training process ran at this process's priority (Ray's workers default to niceness 15)
    assert json.loads((seed_0.run_dir / benchmark.MARKER).read_text())["niceness"] == os.nice(0)
    assert "RAY_worker_niceness" not in os.environ  # set only while the local Ray starts
    # same command, same seed: the same results as the local backend (wall clock and folders aside)
    columns = [column for column in benchmark.RESULT_COLUMNS if column not in ("wall_clock_s", "status", "run_dir")]
    pd.testing.assert_frame_equal(on_ray[columns].iloc[:1], on_local[columns])


def test_iqm_intervals_are_reproducible() -> None:
    rng = np.random.default_rng(0)
    scores = {"a": rng.normal(size=(5, 2)), "b": rng.normal(size=(5, 2))}
    first = benchmark.iqm_with_ci(scores, reps=200)
    np.random.rand(7)  # other users of NumPy's global RNG neither change nor see the bootstrap
    state = np.random.get_state()
    assert benchmark.iqm_with_ci(scores, reps=200) == first
    np.testing.assert_array_equal(np.random.get_state()[1], state[1])
    low, high = first["a"][1:]
    assert low < first["a"][0] < high


def test_action_gaps_script_reads_a_sweep(tmp_path: Path) -> None:
    """benchmarks/action_gaps.py (quoted in docs/results.md) loads every final model of a sweep and reports its gaps."""
    out = tmp_path / "sweep"
    args = ["--algos", "su", "dqn", "--envs", "DeepSea-v0@size=5", "--seeds", "0", "-n", "300", "--eval-freq", "100"]
    assert benchmark.main([*args, "--eval-episodes", "2", "--out", str(out), "--bootstrap-reps", "100", *ZOO_OVERRIDES]) == 0
    script = ROOT / "benchmarks" / "action_gaps.py"
    command = [sys.executable, str(script), "--out", str(out), "--env", "DeepSea-v0@size=5", "--episodes", "2"]
    lines = subprocess.run(command, check=True, capture_output=True, text=True, timeout=300).stdout.splitlines()
    rows = {line.split()[0]: line for line in lines if line.startswith(("su ", "dqn "))}
    assert set(rows) == {"su", "dqn"} and "std of Q" in rows["su"] and "std of Q" not in rows["dqn"]
    # DeepSea returns lie in [-0.01, 1]: two episodes' mean is printed
    assert -0.02 <= float(rows["dqn"].split("greedy return")[1].split()[0]) <= 1.0


@pytest.mark.parametrize(
    ("kwargs", "deterministic"),
    [
        ("size=5", True),
        ("size=5,deterministic=False", False),
        ("size=5,slip=True", False),
        ("size=5,deterministic=False,reward_noise=False", False),
        ("size=5,deterministic=False,slip=False,reward_noise=False", True),
    ],
)
def test_bsuite_rule_column_follows_the_variant(tmp_path: Path, kwargs: str, deterministic: bool) -> None:
    """``episodes_to_solve_bsuite``: 0.9 from episode 1 without noise, 0.8 from episode 100 with either noise source."""
    run = benchmark.RunSpec("su", benchmark.EnvSpec.parse(f"DeepSea-v0@{kwargs}"), 0, 1000, 1000, 1, None, tmp_path)
    log_dir = run.staging_dir / "su" / "DeepSea-v0_1"  # an unfinished run: the zoo's folder in staging
    log_dir.mkdir(parents=True)
    # Good episodes 1-10, then bad ones: the running bad fraction is 0 up to 10, 0.5 at 20, 0.75 at 40, 0.81 at 53
    bad = [0] * 10 + [1] * 190
    lines = ['#{"t_start": 0, "env_id": "DeepSea-v0"}', "r,l,t,bad_episode"]
    lines += [f"0.0,5,{index},{flag}" for index, flag in enumerate(bad)]
    (log_dir / "0.monitor.csv").write_text("\n".join(lines) + "\n")
    row = benchmark.run_metrics(run)
    if deterministic:
        assert row["episodes_to_solve_bsuite"] == 1  # below 0.9 from the first episode on
    else:
        assert row["episodes_to_solve_bsuite"] is None  # the fraction is >= 0.8 from episode 100 on
    assert row["episodes_to_solve_0.8"] == 1  # the from-episode-1 columns stay as they were
