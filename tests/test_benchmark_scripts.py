"""Smoke tests of the shipped probe scripts under benchmarks/ (so that the commands docs/results.md quotes still run)."""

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
