"""The comparison harness (sb3_bdqn.benchmark) end to end on a miniature sweep: 2 algorithms, DeepSea size 5, 1 seed."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("rl_zoo3")
pytest.importorskip("rliable")
pytest.importorskip("matplotlib")

from sb3_bdqn import benchmark

ROOT = Path(__file__).resolve().parent.parent


def test_env_spec_parsing() -> None:
    spec = benchmark.EnvSpec.parse("DeepSea-v0@size=10,deterministic=false")
    assert spec.env_id == "DeepSea-v0"
    assert spec.kwargs == {"size": 10, "deterministic": False}
    assert spec.label == "DeepSea-v0@size=10,deterministic=False"
    assert spec.tag == "DeepSea-v0_size10_deterministicFalse"
    assert spec.zoo_args() == ["--env", "DeepSea-v0", "--env-kwargs", "size:10", "deterministic:False"]
    assert benchmark.EnvSpec.parse("MinAtar/Breakout-v1").tag == "MinAtar-Breakout-v1"


def test_miniature_sweep(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The training subprocesses import sb3_bdqn from the source tree
    monkeypatch.setenv("PYTHONPATH", str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = tmp_path / "bench"
    args = ["--algos", "bdqn", "dqn", "--envs", "DeepSea-v0@size=5", "--seeds", "0", "-n", "300"]
    args += ["--eval-freq", "100", "--eval-episodes", "2", "--conf-dir", str(ROOT / "benchmarks" / "hyperparams")]
    args += ["--out", str(out), "--bootstrap-reps", "100", "--", "-params", "learning_starts:100", "target_update_interval:50"]
    assert benchmark.main(args) == 0

    results = pd.read_csv(out / "results.csv")
    assert sorted(results["algo"]) == ["bdqn", "dqn"]
    assert set(results["env"]) == {"DeepSea-v0@size=5"}
    assert (results["budget"] == 300).all()
    assert (results["timesteps"] == 300).all()  # 60 episodes of 5 steps, all in the Monitor log
    assert (results["episodes"] == 60).all()
    assert results["status"].eq("done").all()
    assert results["final_eval_mean"].notna().all()
    # DeepSea columns from the Monitor's info_keywords (monitor_kwargs of the presets)
    assert results["bad_episode_fraction"].between(0, 1).all()
    assert results["treasures"].notna().all()
    for log_dir in results["run_dir"]:
        monitor = pd.read_csv(Path(log_dir) / "0.monitor.csv", skiprows=1)
        assert {"bad_episode", "treasure"} <= set(monitor.columns)
        assert (Path(log_dir) / "evaluations.npz").is_file()

    png = out / "curves_DeepSea-v0_size5.png"
    assert png.is_file() and png.stat().st_size > 1000
    summary = (out / "summary.md").read_text()
    assert "## DeepSea-v0@size=5" in summary
    assert "| bdqn | 1 | 300 |" in summary and "| dqn | 1 | 300 |" in summary
    assert "episodes to solve @0.8" in summary

    # A rerun skips the finished runs (and keeps their logs)
    monitor_files = sorted(out.glob("logs/*/*/seed_0/*/*/0.monitor.csv"))
    assert len(monitor_files) == 2
    mtimes = [path.stat().st_mtime_ns for path in monitor_files]
    assert benchmark.main(args) == 0
    rerun = pd.read_csv(out / "results.csv")
    assert rerun["status"].eq("done (skipped)").all()
    assert [path.stat().st_mtime_ns for path in monitor_files] == mtimes
    pd.testing.assert_series_equal(rerun["wall_clock_s"], results["wall_clock_s"])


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
