"""benchmarks/deep_sea_prior_ablation.py: randomized prior functions with and without SU's model in one network."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import torch as th

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "deep_sea_prior_ablation.py"


def load_script():
    spec = importlib.util.spec_from_file_location("deep_sea_prior_ablation", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_participation_ratio_counts_the_directions_of_the_rows():
    ablation = load_script()
    # n one-hot rows, centred: n - 1 equal eigenvalues
    assert abs(ablation.participation_ratio(th.eye(6)) - 5.0) < 1e-9
    # every row on one line: one direction
    line = th.arange(8.0).unsqueeze(1) * th.tensor([[1.0, -2.0, 0.5]])
    assert abs(ablation.participation_ratio(line) - 1.0) < 1e-9


def test_runs_stop_at_bsuites_solve_episode_are_not_rerun_and_are_reported(tmp_path: Path):
    command = [sys.executable, str(SCRIPT), "run", str(tmp_path), "--variants", "rpf", "su_rpf_ensemble_torso"]
    command += ["--sizes", "4", "--seeds", "0", "--episodes", "300"]
    subprocess.run(command, check=True, capture_output=True, text=True, timeout=300)
    rows = [json.loads(line) for line in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert [row["variant"] for row in rows] == ["rpf", "su_rpf_ensemble_torso"]
    for row in rows:
        # The prior ensemble solves N = 4 inside the budget and the run stops there
        assert row["solved_at"] is not None and row["episodes"] == row["solved_at"] < 300
        assert row["treasures"] > 0
    again = subprocess.run(command, check=True, capture_output=True, text=True, timeout=300)
    assert again.stdout == ""
    assert len((tmp_path / "runs.jsonl").read_text().splitlines()) == 2
    report = subprocess.run([sys.executable, str(SCRIPT), "report", str(tmp_path)], check=True, capture_output=True, text=True)
    assert f"| rpf | 10 | 5 | 0 | 4 | {rows[0]['solved_at']} | {rows[0]['treasures']} | 300 |" in report.stdout
