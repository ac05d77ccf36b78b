"""The Atari 100k presets (one schedule shared by DQN, BDQN and SU) and benchmarks/atari100k.py's evaluation and report."""

import csv
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PRESETS = ROOT / "hyperparams" / "atari100k"
SHARED = (
    "env_wrapper",
    "frame_stack",
    "policy",
    "n_timesteps",
    "buffer_size",
    "optimize_memory_usage",
    "replay_buffer_class",
    "learning_starts",
    "target_update_interval",
    "train_freq",
    "gradient_steps",
    "batch_size",
    "gamma",
    "learning_rate",
    "max_grad_norm",
)


def preset(algo: str) -> dict:
    return yaml.safe_load((PRESETS / f"{algo}.yml").read_text())["atari"]


def optimizer_of(section: dict) -> tuple[str, dict]:
    """The optimizer class and kwargs of a preset's policy_kwargs string, as the zoo evaluates it."""
    import torch as th

    kwargs = eval(section["policy_kwargs"], {"th": th, "dict": dict, "sb3_bdqn": __import__("sb3_bdqn")})
    return kwargs["optimizer_class"].__name__, kwargs["optimizer_kwargs"]


def test_the_three_presets_share_one_schedule():
    sections = {algo: preset(algo) for algo in ("dqn", "bdqn", "su")}
    for key in SHARED:
        values = {algo: section.get(key) for algo, section in sections.items()}
        assert len({json.dumps(value, sort_keys=True) for value in values.values()}) == 1, (key, values)
    assert len({json.dumps(optimizer_of(section)) for section in sections.values()}) == 1
    assert sections["dqn"]["n_timesteps"] == 1e5 and sections["dqn"]["buffer_size"] == 100_000


def test_evaluate_and_report_a_small_sweep(tmp_path: Path):
    """300-step runs of the three presets, their final models played for 2 games each, then the report's tables."""
    out = tmp_path / "sweep"
    harness = [sys.executable, "-m", "sb3_bdqn.zoo.benchmark", "--algos", "dqn", "bdqn", "su", "--envs", "PongNoFrameskip-v4"]
    harness += ["--seeds", "0", "-n", "300", "--eval-freq", "300", "--eval-episodes", "1", "--conf-dir", str(PRESETS)]
    harness += ["--out", str(out), "--jobs", "2", "--bootstrap-reps", "50", "--", "-params", "learning_starts:100"]
    subprocess.run(harness, check=True, capture_output=True, text=True, timeout=600, cwd=ROOT)
    script = ROOT / "benchmarks" / "atari100k.py"
    evaluation = [sys.executable, str(script), "evaluate", str(out), "--episodes", "2", "--jobs", "2"]
    subprocess.run(evaluation, check=True, timeout=600)
    with open(out / "final_eval.csv") as file:
        rows = {row["algo"]: row for row in csv.DictReader(file)}
    assert sorted(rows) == ["bdqn", "dqn", "su"]
    for row in rows.values():
        scores = json.loads(row["scores"])
        assert row["game"] == "Pong" and len(scores) == 2 and float(row["mean"]) == pytest.approx(np.mean(scores))
        # whole games, unclipped: a Pong game ends when one side has 21 points, each point a reward of +-1
        assert all(-21 <= score <= 21 and score == int(score) and abs(score) >= 1 for score in scores)
    # a rerun skips the evaluated runs
    subprocess.run([sys.executable, str(script), "evaluate", str(out), "--episodes", "2"], check=True, timeout=600)
    with open(out / "final_eval.csv") as file:
        assert len(list(csv.DictReader(file))) == 3
    # one run at a time plays the same games
    (out / "final_eval.csv").rename(tmp_path / "final_eval_2_jobs.csv")
    subprocess.run(evaluation[:-2], check=True, timeout=600)
    with open(out / "final_eval.csv") as file:
        assert {row["algo"]: row["scores"] for row in csv.DictReader(file)} == {a: r["scores"] for a, r in rows.items()}
    # the greedy play on policy.q_net is predict's: the same first game
    actions = subprocess.run(
        [sys.executable, str(script), "actions", str(out), "--games", "1"], check=True, capture_output=True, text=True
    ).stdout
    for algo, row in rows.items():
        line = next(line for line in actions.splitlines() if line.startswith(f"| {algo} | Pong | 0 | 1 | "))
        assert float(line.split(" | ")[4]) == json.loads(row["scores"])[0], line
        distinct = int(line.split(" | ")[6].split(" of ")[0])
        assert 1 <= distinct <= 6 and float(line.split(" | ")[8].rstrip(" |")) >= 0
    # the features the last linear layer reads: phi(x) for BDQN, phi and psi for SU, the penultimate layer for DQN
    features = subprocess.run(
        [sys.executable, str(script), "features", str(out), "--steps", "40"], check=True, capture_output=True, text=True
    ).stdout
    lines = {line.split(" | ")[0].lstrip("| "): line for line in features.splitlines() if " | Pong | 0 | 40 | " in line}
    assert sorted(lines) == ["bdqn", "dqn", "su"], features
    kinds = {"dqn": ["penultimate 512"], "bdqn": ["phi(x) 512"], "su": ["phi(s,a) 64", "psi(s,a) 64"]}
    for algo, line in lines.items():
        cells = line.rstrip(" |").split(" | ")
        assert 1 <= int(cells[4].split(" of ")[0]) <= 6
        directions = dict(part.split(": ") for part in cells[6].split("; "))
        assert list(directions) == kinds[algo], line
        assert all(1 <= float(ratio) <= 512 for ratio in directions.values()), line
    scores = json.loads(rows["dqn"]["scores"])
    report = subprocess.run(
        [sys.executable, str(script), "report", str(out), "--reps", "50"], check=True, capture_output=True, text=True
    ).stdout
    published = json.loads((ROOT / "benchmarks/results/atari100k/published/SPR.json").read_text())["Pong"]
    assert "| Pong | -20.7 | 14.6 | " in report and f"{np.mean(published):.1f}" in report
    normalised = (np.mean(scores) + 20.7) / (14.6 + 20.7)
    assert f"| dqn (1 seeds) | {normalised:.3f} [" in report
    assert "| SPR (published, 100 runs) |" in report
    with open(out / "results.csv") as file:
        walls = {row["algo"]: float(row["wall_clock_s"]) for row in csv.DictReader(file)}
    for algo in ("bdqn", "su"):
        ratio = walls[algo] / walls["dqn"]
        expected = f"median {ratio:.3f}, range {ratio:.3f}-{ratio:.3f} over 1 pairs"
        assert f"{algo} / dqn training wall-clock, same game and seed: {expected}" in report
    figure = tmp_path / "curves.png"
    curves = subprocess.run(
        [sys.executable, str(script), "curves", str(out), "--output", str(figure)], check=True, capture_output=True, text=True
    ).stdout
    assert f"{figure}: 3 runs, 1 games" in curves and figure.read_bytes().startswith(b"\x89PNG")


def load_script():
    spec = importlib.util.spec_from_file_location("atari100k", ROOT / "benchmarks" / "atari100k.py")
    assert spec is not None and spec.loader is not None
    atari100k = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(atari100k)
    return atari100k


def test_an_agents_intervals_do_not_depend_on_the_agents_beside_it():
    atari100k = load_script()
    rng = np.random.default_rng(0)
    ours, published = rng.normal(size=(2, 8)), rng.normal(size=(100, 8))
    alone = atari100k.aggregates({"published": published}, reps=200)["published"]
    beside = atari100k.aggregates({"ours": ours, "published": published}, reps=200)
    assert beside["published"] == alone
    iqm, low, high = beside["ours"]["IQM"]
    assert low < iqm < high and (low, high) != alone["IQM"][1:]


def test_participation_ratio_counts_the_directions_features_vary_along():
    participation_ratio = load_script().participation_ratio
    rng = np.random.default_rng(0)
    # k equal directions in a d-dim space, rotated and offset: k (up to the sampling error of the covariance)
    basis, _ = np.linalg.qr(rng.normal(size=(16, 16)))
    for k in (1, 4, 16):
        samples = rng.normal(size=(20_000, k)) @ basis[:k] + 5.0
        assert participation_ratio(samples) == pytest.approx(k, rel=0.05)
    # two directions of variance 1 and 1/4: (1 + 1/4)^2 / (1 + 1/16) = 1.47
    samples = rng.normal(size=(20_000, 2)) * [1.0, 0.5]
    assert participation_ratio(samples) == pytest.approx(1.25**2 / (1 + 1 / 16), rel=0.05)
    # (N, |A|, d) features: every (state, action) pair is a sample
    assert participation_ratio(samples.reshape(1000, 20, 2)) == participation_ratio(samples)


def test_training_summarises_each_runs_monitor(tmp_path: Path):
    """First, last and best rolling mean of the training games, read from a run's Monitor file."""
    run_dir = tmp_path / "logs" / "dqn" / "PongNoFrameskip-v4_1"
    run_dir.mkdir(parents=True)
    command = ["python", "--algo", "dqn", "--env", "PongNoFrameskip-v4", "--seed", "3", "-n", "1000"]
    (run_dir / "result.json").write_text(json.dumps({"wall_clock_s": 10.0, "command": command}))
    scores = [-21, -20, -19, -15, -18, -21, -17]
    lengths = [400, 800, 1200, 400, 800, 400, 800]  # frames: 4 per agent step
    rows = "".join(f"{r},{length},{i}.0\n" for i, (r, length) in enumerate(zip(scores, lengths, strict=True)))
    (run_dir / "0.monitor.csv").write_text('#{"t_start": 0.0, "env_id": "PongNoFrameskip-v4"}\nr,l,t\n' + rows)
    script = ROOT / "benchmarks" / "atari100k.py"
    stdout = subprocess.run(
        [sys.executable, str(script), "training", str(tmp_path), "--window", "3"], check=True, capture_output=True, text=True
    ).stdout
    rolling = np.convolve(scores, np.ones(3) / 3, mode="valid")
    peak = int(np.argmax(rolling))  # the third to fifth games (-19, -15, -18), the fifth ending at 3,600 frames
    end_step = sum(lengths[: peak + 3]) / 4
    first, last = np.mean(scores[:3]), np.mean(scores[-3:])
    expected = f"| dqn | Pong | 3 | 7 | {first:.1f} | {last:.1f} | {rolling[peak]:.1f} ({end_step:.0f}) |"
    assert expected == "| dqn | Pong | 3 | 7 | -20.0 | -18.7 | -17.3 (900) |"
    assert expected in stdout.splitlines(), stdout
