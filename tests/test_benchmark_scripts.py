"""Smoke tests of the shipped probe scripts under benchmarks/ (so that the commands the documentation quotes still run)."""

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "su_feature_scale.py"


def scale_rows(*overrides: str) -> list[list[float]]:
    command = [sys.executable, str(SCRIPT), "--env", "CartPole-v1", "--seed", "0", "-n", "1200", "--every", "400"]
    output = subprocess.run([*command, *overrides], check=True, capture_output=True, text=True, timeout=300).stdout
    return [[float(value) for value in line.split()] for line in output.splitlines() if line.strip()[:1].isdigit()]


def test_su_feature_scale_reports_the_free_scales():
    rows = scale_rows()
    assert [row[0] for row in rows] == [400, 800, 1200] and all(len(row) == 8 for row in rows)
    # the CartPole preset normalises phi (column |phi|); without it, its norm is whatever the network gives
    assert all(abs(row[2] - 1.0) < 1e-3 for row in rows)
    unnormalized = scale_rows(
        "policy_kwargs=dict(net_arch=[256, 256], phi_net_arch=[], reward_features_dim=64, psi_init=None, "
        "normalize_reward_features=False)"
    )
    assert any(abs(row[2] - 1.0) > 0.1 for row in unnormalized)


def test_aggregate_iqm_normalises_per_env(tmp_path: Path):
    """benchmarks/aggregate_iqm.py: per-env min-max normalisation, then the IQM over (seed, env) scores."""
    script = SCRIPT.parent / "aggregate_iqm.py"
    # env a spans 0..10, env b 100..200: "good" tops both on every seed, "mid" sits halfway on a and at b's bottom
    finals = {("good", "a"): 10, ("mid", "a"): 5, ("bad", "a"): 0, ("good", "b"): 200, ("mid", "b"): 100, ("bad", "b"): 100}
    lines = ["algo,env,seed,final_eval_mean"]
    lines += [f"{algo},{env},{seed},{value}" for (algo, env), value in finals.items() for seed in range(3)]
    (tmp_path / "results.csv").write_text("\n".join(lines) + "\n")
    command = [sys.executable, str(script), "--out", str(tmp_path), "--envs", "a", "b", "--reps", "50"]
    output = subprocess.run(command, check=True, capture_output=True, text=True, timeout=120).stdout
    iqm = {line.split()[0]: float(line.split()[1]) for line in output.splitlines()[1:]}
    # mid: scores 0.5 x 3 and 0 x 3; the IQM trims the lowest and highest 25% of the 6 (1.5 each): 0.25
    assert iqm == {"bad": 0.0, "good": 1.0, "mid": 0.25}
    missing = subprocess.run([*command[:-4], "a", "c"], capture_output=True, text=True, timeout=120)
    assert missing.returncode != 0 and "missing" in missing.stderr
    # every run scoring the same on env b leaves nothing to normalise by: an error, not a division by zero
    flat = [line for line in lines if ",b," not in line]
    flat += [f"{algo},b,{seed},7" for algo in ("good", "mid", "bad") for seed in range(3)]
    (tmp_path / "results.csv").write_text("\n".join(flat) + "\n")
    constant = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert constant.returncode != 0 and "['b']" in constant.stderr


def test_aggregate_iqm_scores_the_last_evaluations(tmp_path: Path):
    """--last-evaluations K: each run's mean over its last K evaluations; a later --out replaces the same run."""
    import numpy as np

    script = SCRIPT.parent / "aggregate_iqm.py"

    def sweep(folder: Path, curves: dict[tuple[str, int], list[float]]) -> None:
        lines = ["algo,env,seed,final_eval_mean,run_dir"]
        for (algo, seed), curve in curves.items():
            run_dir = folder / "logs" / algo / f"a_{seed + 1}"
            run_dir.mkdir(parents=True)
            results = np.repeat(np.array(curve)[:, None], 2, axis=1)  # two evaluation episodes per evaluation
            np.savez(run_dir / "evaluations.npz", timesteps=np.arange(len(curve)), results=results)
            lines.append(f"{algo},a,{seed},{curve[-1]},{run_dir}")
        (folder / "results.csv").write_text("\n".join(lines) + "\n")

    # "up" tops the final evaluations only; over the last three "flat" is ahead
    sweep(tmp_path / "first", {("up", 0): [0, 0, 0, 9], ("flat", 0): [5, 5, 5, 5], ("up", 1): [0, 0, 0, 9]})
    command = [sys.executable, str(script), "--envs", "a", "--reps", "50", "--per-env", "--out", str(tmp_path / "first")]

    def per_env(*extra: str) -> dict[str, str]:
        output = subprocess.run([*command, *extra], check=True, capture_output=True, text=True, timeout=120).stdout
        rows = [line.split() for line in output.splitlines() if line.startswith("  a ")]
        return {row[1]: " ".join(row[2:]) for row in rows}

    # the second sweep adds flat's seed 1 and reruns up's seed 1, which replaces the first sweep's
    sweep(tmp_path / "second", {("flat", 1): [5, 5, 5, 5], ("up", 1): [1, 1, 1, 1]})
    assert per_env(str(tmp_path / "second")) == {"flat": "5 (5, 5)", "up": "5 (9, 1)"}
    assert per_env(str(tmp_path / "second"), "--last-evaluations", "3") == {"flat": "5 (5, 5)", "up": "2 (3, 1)"}
    # a sweep folder moved elsewhere: its runs are found under OUT/logs although results.csv names the old paths
    (tmp_path / "first").rename(tmp_path / "moved")
    command[-1] = str(tmp_path / "moved")
    assert per_env(str(tmp_path / "second"), "--last-evaluations", "3") == {"flat": "5 (5, 5)", "up": "2 (3, 1)"}
    too_few = subprocess.run([*command, "--last-evaluations", "5"], capture_output=True, text=True, timeout=120)
    assert too_few.returncode != 0 and "fewer evaluations" in too_few.stderr


def test_su_noise_diagnostics_prints_a_window_line_and_the_summary():
    script = SCRIPT.parent / "su_noise_diagnostics.py"
    command = [sys.executable, str(script), "--variant", "reward_noise", "--size", "4", "--episodes", "40"]
    command += ["--window", "20", "policy_draws=joint", "policy_noise_scale=1.0"]
    output = subprocess.run(command, check=True, capture_output=True, text=True, timeout=300).stdout.splitlines()
    windows = [line for line in output if line.startswith("ep ")]
    assert [line.split()[1] for line in windows] == ["20", "40"]
    assert all("H(pi_hat)" in line and "w_vs_blr" in line and "r_std@new" in line for line in windows)
    import json

    summary = json.loads(output[-1])
    assert summary["variant"] == "reward_noise" and summary["episodes"] == 40
    assert summary["overrides"] == {"policy_draws": "'joint'", "policy_noise_scale": "1.0"}
    assert len(summary["depth_per_window"]) == 2


def test_su_deep_sea_fingerprint_is_reproducible():
    """Two runs of the fingerprint in one environment print the same digests (what comparing code versions needs)."""
    script = SCRIPT.parent / "su_deep_sea_fingerprint.py"
    runs = [
        subprocess.run(
            [sys.executable, str(script), "--episodes", "20"], check=True, capture_output=True, text=True, timeout=300
        ).stdout
        for _ in range(2)
    ]
    lines = [line for line in runs[0].splitlines() if line.startswith(("deterministic", "stochastic"))]
    assert len(lines) == 2 and all(len(line.rsplit(" ", 1)[1]) == 64 for line in lines)
    assert runs[0] == runs[1]


def test_final_scores_counts_runs_finished_in_earlier_sweeps(tmp_path: Path):
    """benchmarks/final_scores.py: a run an earlier sweep finished ("done (skipped)") counts as much as one this sweep
    ran ("done"); a failed run does not."""
    script = SCRIPT.parent / "final_scores.py"
    lines = ["algo,env,seed,final_eval_mean,status", "su,a,0,1.0,done", "su,a,1,3.0,done (skipped)", "su,a,2,99.0,failed"]
    (tmp_path / "results.csv").write_text("\n".join(lines) + "\n")
    command = [sys.executable, str(script), str(tmp_path), "--png", str(tmp_path / "scores.png")]
    output = subprocess.run(command, check=True, capture_output=True, text=True, timeout=120).stdout
    assert output.strip() == "a: su 2"
    assert (tmp_path / "scores.png").stat().st_size > 0
