"""benchmarks/deep_sea_peers.py (SU beside bsuite's boot_dqn and HyperAgent) and benchmarks/su_torso_probe.py."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PEERS = ROOT / "benchmarks" / "deep_sea_peers.py"
PROBE = ROOT / "benchmarks" / "su_torso_probe.py"
TABULAR = (
    "dict(policy_kwargs=dict(net_arch=[], phi_net_arch=[20], reward_features_dim=20, psi_init=1.0, "
    "normalize_reward_features=False), learning_starts=0, batch_size=100, gamma=1.0, train_freq=(1, 'episode'), "
    "gradient_steps=40, target_update_interval=1, max_grad_norm=None)"
)


def test_su_runs_stop_at_bsuites_solve_episode_and_are_not_rerun(tmp_path: Path):
    command = [sys.executable, str(PEERS), "run", str(tmp_path), "--agents", "su", "--sizes", "4", "--seeds", "0"]
    command += ["--episodes", "300", "--su-kwargs", TABULAR, "--jobs", "1"]
    first = subprocess.run(command, check=True, capture_output=True, text=True, timeout=300)
    assert "1 runs to go" in first.stdout
    (row,) = [json.loads(line) for line in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert row["agent"] == "su" and row["size"] == 4 and row["mapping_seed"] == 42 and row["su_kwargs"] == TABULAR
    # The tabular settings solve N = 4 well inside the budget, and the run stops there
    assert row["solved_at"] is not None and row["episodes"] == row["solved_at"] < 300
    assert row["steps"] == 4 * row["episodes"]
    again = subprocess.run(command, check=True, capture_output=True, text=True, timeout=300)
    assert "0 runs to go (1 finished before)" in again.stdout


def test_report_gives_medians_per_size_and_bsuites_score_per_seed(tmp_path: Path):
    def row(agent: str, size: int, seed: int, solved_at: int | None) -> dict:
        return dict(
            agent=agent,
            size=size,
            seed=seed,
            mapping_seed=42,
            stochastic=False,
            su_kwargs="",
            solved_at=solved_at,
            episodes=solved_at or 1000,
            steps=1,
            wall_clock_s=float(size + seed),
        )

    rows = [row("boot_dqn", 10, 0, 80), row("boot_dqn", 10, 1, 120), row("boot_dqn", 10, 2, None)]
    # N = 12: solved at 5,000 is later than 2^12 + 100 = 4,196, so it does not count in the score
    rows += [row("boot_dqn", 12, 0, 5000), row("boot_dqn", 12, 1, 300), row("boot_dqn", 12, 2, 400)]
    (tmp_path / "runs.jsonl").write_text("".join(json.dumps(item) + "\n" for item in rows))
    report = subprocess.run(
        [sys.executable, str(PEERS), "report", str(tmp_path)], check=True, capture_output=True, text=True, timeout=120
    ).stdout
    assert "| 10 | 120 (80, 120, not in 1000) |" in report
    assert "| 12 | 400 (5000, 300, 400) |" in report
    assert "seed 0: 0.50 over 2 sizes; seed 1: 1.00 over 2 sizes; seed 2: 0.50 over 2 sizes" in report


def test_the_probe_tells_the_tabular_heads_from_a_torso():
    """
    On the tabular heads (one-hot states into phi and psi), never-taken pairs keep a larger posterior std of Q than
    taken ones (2.4x here); through SU's default MLP torso they do not (1.0x): the probe's diagnosis.
    """
    command = [sys.executable, str(PROBE), "--size", "6", "--seed", "100", "--episodes", "60", "--every", "60"]
    ratios = {}
    for preset in ("deep_sea", "defaults"):
        output = subprocess.run([*command, "--preset", preset], check=True, capture_output=True, text=True, timeout=300)
        line = next(text for text in output.stdout.splitlines() if text.startswith("ep "))
        std_new, std_seen = (float(value) for value in line.split("std new/seen ")[1].split()[0].split("/"))
        ratios[preset] = std_new / std_seen
        summary = json.loads(output.stdout.splitlines()[-1])
        assert summary["episodes"] == 60 and summary["preset"] == preset
    assert ratios["deep_sea"] > 1.5 > 1.2 > ratios["defaults"]
