"""benchmarks/deepsea_scaling.py (bsuite's DeepSea score and the scaling plot) on a tiny synthetic harness folder."""

from __future__ import annotations

import json
import math
import runpy
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "deepsea_scaling.py"


@pytest.fixture(scope="module")
def scaling() -> dict:
    return runpy.run_path(str(SCRIPT))


def write_run(out: Path, algo: str, size: int, seed: int, bad: list[int], depth: list[int] | None = None) -> dict:
    """A finished run as the harness leaves it: Monitor log in logs/<algo>/<TAG>_<K>/, and its results.csv row."""
    run_dir = out / "logs" / algo / f"DeepSea-v0_size{size}_{seed + 1}"
    run_dir.mkdir(parents=True)
    columns = dict(r=np.zeros(len(bad)), l=np.full(len(bad), size), t=np.arange(len(bad)), bad_episode=bad)
    if depth is not None:
        columns["diagonal_depth"] = depth
    with open(run_dir / "0.monitor.csv", "w") as file:
        file.write(json.dumps({"t_start": 0.0, "env_id": "DeepSea-v0"}) + "\n")
        pd.DataFrame(columns).to_csv(file, index=False)
    return dict(
        algo=algo, env=f"DeepSea-v0@size={size}", env_id="DeepSea-v0", env_kwargs=json.dumps({"size": size}),
        seed=seed, budget=10_000 * size, wall_clock_s=10.0 * size, status="done", run_dir=str(run_dir),
    )  # fmt: skip


def test_scaling_report_and_plot(tmp_path: Path, scaling: dict) -> None:
    out = tmp_path / "sweep"
    rows = [
        # N = 10: solved at episode 11 (9 bad then good: 9/11 < 0.9; bsuite logs 12 -> 12), 0.8 at 12
        write_run(out, "su", 10, 0, [1] * 9 + [0] * 5, depth=[1] * 9 + [10] * 5),
        # N = 10, seed 1: never below 0.9 -> unsolved
        write_run(out, "su", 10, 1, [1] * 30, depth=[0, 2] * 15),
        # N = 12, seed 0: solved at 0.9 (logged 20) but at 0.8 only later (logged 25)
        write_run(out, "su", 12, 0, [1] * 17 + [0] * 8, depth=[1] * 17 + [12] * 8),
    ]
    # A failed run is ignored
    rows.append({**rows[0], "seed": 2, "status": "failed (exit 1)"})
    pd.DataFrame(rows).to_csv(out / "results.csv", index=False)

    runs = scaling["load_runs"]([out])
    assert len(runs) == 3
    by_key = {(run.size, run.seed): run for run in runs}
    assert by_key[(10, 0)].solved_at == {0.9: 12, 0.8: 12}
    assert by_key[(10, 1)].solved_at == {0.9: None, 0.8: None}
    assert by_key[(12, 0)].solved_at == {0.9: 20, 0.8: 25}
    assert scaling["load_runs"]([out], every_episode=True)[0].solved_at == {0.9: 11, 0.8: 12}
    # Mean depth over all episodes, and over the episodes before the 0.9 solve (logged episode 12 -> first 11)
    assert by_key[(10, 0)].mean_depth == pytest.approx((9 + 50) / 14)
    assert by_key[(10, 0)].mean_depth_before_solved == pytest.approx((9 + 20) / 11)
    assert by_key[(10, 1)].mean_depth_before_solved == pytest.approx(1.0)

    # bsuite score: fraction of the sweep's sizes solved, per seed; sizes not run count as failures
    assert scaling["scores"](runs, [10, 12], 0.9) == {0: 1.0, 1: 0.0}
    assert scaling["scores"](runs, list(range(10, 51, 2)), 0.9) == {0: pytest.approx(2 / 21), 1: 0.0}
    # Before 2^N + 100: a solve at episode 1124 does not count at N = 10, 1123 does; nor beyond the budget
    run = by_key[(10, 0)]
    for solved, expected in ((1123, True), (1124, False)):
        run.solved_at[0.9] = solved
        run.budget_episodes = 10_000
        assert run.counts(0.9) is expected
    run.solved_at[0.9], run.budget_episodes = 500, 400
    assert not run.counts(0.9)
    assert math.isinf(scaling["median_solved"]([None, None, 5])) and scaling["median_solved"]([3, None, 5]) == 5
    # Growth exponent: with N = 10 unsolved on both seeds, only N = 12 has a finite median -> NaN
    run.solved_at[0.9] = None
    assert math.isnan(scaling["growth_exponent"](runs))
    run.solved_at[0.9] = 12

    png = tmp_path / "img" / "scaling.png"
    text = tmp_path / "scaling.md"
    assert scaling["main"]([str(out), "--png", str(png), "--text", str(text)]) == 0
    report = text.read_text()
    assert "| su | 2 of 21 (10, 12) | 3 |" in report
    assert "0.048 [0.095, 0.000]" in report  # mean over seeds at 0.9: (2/21 + 0) / 2
    assert "| 10 | 2 | not solved | 12, not solved |" in report
    assert "| 2/3 | - |" in report  # one finite median (N = 12): no growth exponent
    assert png.stat().st_size > 10_000


def test_growth_exponent_of_a_power_law(scaling: dict) -> None:
    """Medians that follow 3 N^2.5 exactly give the exponent 2.5; a size solved on fewer than half the seeds is left out."""

    def run(size: int, seed: int, solved: float | None) -> object:
        return scaling["Run"]("su", size, seed, 10_000, 10_000, 1.0, solved_at={0.9: solved})

    # the seeds spread around the law, the median (seed 1) on it
    runs = [run(size, seed, 3 * size**2.5 * (1 + 0.1 * (seed - 1))) for size in (10, 20, 40) for seed in range(3)]
    runs += [run(50, 0, 10.0), run(50, 1, None), run(50, 2, None)]  # median unsolved: left out
    assert scaling["growth_exponent"](runs) == pytest.approx(2.5)


def test_scaling_without_results_csv(tmp_path: Path, scaling: dict) -> None:
    """A sweep still running has no results.csv: the finished runs' result.json markers stand in."""
    out = tmp_path / "sweep"
    row = write_run(out, "bdqn", 10, 2, [1] * 9 + [0] * 5)
    marker = dict(wall_clock_s=12.5, command=["python", "-c", "...", "--algo", "bdqn", "-n", "30000"])
    (Path(row["run_dir"]) / "result.json").write_text(json.dumps(marker))
    (out / "logs" / "bdqn" / "DeepSea-v0_size10_3_unfinished").mkdir()  # no marker, ignored
    [run] = scaling["load_runs"]([out])
    assert (run.algo, run.size, run.seed, run.budget_episodes, run.wall_clock_s) == ("bdqn", 10, 2, 3000, 12.5)
    assert run.solved_at[0.9] == 12 and math.isnan(run.mean_depth)
    # Two folders: algorithms labelled by folder
    assert {r.algo for r in scaling["load_runs"]([out, out])} == {"bdqn (sweep)"}
