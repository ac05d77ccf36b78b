"""benchmarks/deepsea_scaling.py (bsuite's DeepSea score and the scaling plot) on a tiny synthetic harness folder."""

from __future__ import annotations

import json
import math
import runpy
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sb3_bdqn.zoo.benchmark import EnvSpec, RunSpec

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "deepsea_scaling.py"


@pytest.fixture(scope="module")
def scaling() -> dict:
    return runpy.run_path(str(SCRIPT))


def write_run(
    out: Path,
    algo: str,
    size: int,
    seed: int,
    bad: list[int],
    depth: list[int] | None = None,
    kwargs: dict | None = None,
    budget_episodes: int = 10_000,
    treasure: list[int] | None = None,
) -> dict:
    """A finished run as the harness leaves it: Monitor log in logs/<algo>/<TAG>_<K>/, and its results.csv row."""
    env = EnvSpec("DeepSea-v0", tuple({"size": size, **(kwargs or {})}.items()))
    run_dir = out / "logs" / algo / f"{env.tag}_{seed + 1}"
    run_dir.mkdir(parents=True)
    columns = dict(r=np.zeros(len(bad)), l=np.full(len(bad), size), t=np.arange(len(bad)), bad_episode=bad)
    if depth is not None:
        columns["diagonal_depth"] = depth
    if treasure is not None:
        columns["treasure"] = treasure
    with open(run_dir / "0.monitor.csv", "w") as file:
        file.write("#" + json.dumps({"t_start": 0.0, "env_id": "DeepSea-v0"}) + "\n")  # the Monitor header
        pd.DataFrame(columns).to_csv(file, index=False)
    return dict(
        algo=algo, env=env.label, env_id="DeepSea-v0", env_kwargs=json.dumps(env.kwargs),
        seed=seed, budget=budget_episodes * size, wall_clock_s=10.0 * size, status="done", run_dir=str(run_dir),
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


def test_variants_are_classified_by_env_kwargs(scaling: dict) -> None:
    """bsuite's two variants, the one-noise-source ablations, and other problem-changing kwargs in the label."""
    classify = scaling["classify"]
    assert classify({"size": 10}) == ("deep_sea", False)
    assert classify({"size": 10, "deterministic": False}) == ("deep_sea_stochastic", True)
    assert classify({"size": 10, "deterministic": False, "reward_noise": False}) == ("deep_sea (slip only)", True)
    assert classify({"size": 10, "deterministic": False, "slip": False}) == ("deep_sea (reward noise only)", True)
    assert classify({"size": 10, "reward_noise": True}) == ("deep_sea (reward noise only)", True)
    # Explicit flags that give bsuite's variant are that variant; the default mapping seed changes nothing
    assert classify({"size": 10, "deterministic": False, "slip": True, "reward_noise": True, "mapping_seed": 42}) == (
        "deep_sea_stochastic",
        True,
    )
    assert classify({"size": 10, "mapping_seed": 7}) == ("deep_sea (mapping_seed=7)", False)
    assert classify({"size": 10, "deterministic": False, "slip": False, "mapping_seed": None}) == (
        "deep_sea (reward noise only, mapping_seed=None)",
        True,
    )


def test_stochastic_runs_are_scored_by_bsuite_stochastic_rule(tmp_path: Path, scaling: dict) -> None:
    """deep_sea_stochastic and the ablations: running bad-episode fraction < 0.8, looking from episode 100 on."""
    out = tmp_path / "sweep"
    stochastic = {"deterministic": False}
    rows = [
        # deterministic N = 10: solved at (logged) episode 12 under 0.9 from episode 1
        write_run(out, "su", 10, 0, [1] * 9 + [0] * 5),
        # stochastic N = 10: 20 good episodes, then bad ones: the fraction is < 0.8 up to episode 99 (79/99) and 0.8 at
        # episode 100, then above it: solved at episode 1 under 0.9 from episode 1, never under bsuite's stochastic rule
        write_run(out, "su", 10, 0, [0] * 20 + [1] * 180, depth=[10] * 20 + [2] * 180, kwargs=stochastic),
        # stochastic N = 12: 100 bad then good: 100/140 < 0.8 (logged 140), 100/120 < 0.9 (logged 120)
        write_run(out, "su", 12, 0, [1] * 100 + [0] * 100, depth=[1] * 100 + [12] * 100, kwargs=stochastic),
        # ablation (slip only): 20 bad, then good: 20/30 < 0.8 from episode 30 on, but the rule looks from 100 on
        write_run(out, "su", 10, 0, [1] * 20 + [0] * 180, kwargs={**stochastic, "reward_noise": False}),
    ]
    pd.DataFrame(rows).to_csv(out / "results.csv", index=False)
    runs = scaling["load_runs"]([out])
    by_key = {(run.variant, run.size): run for run in runs}
    assert set(by_key) == {("deep_sea", 10), ("deep_sea_stochastic", 10), ("deep_sea_stochastic", 12)} | {
        ("deep_sea (slip only)", 10)
    }
    dips_early = by_key[("deep_sea_stochastic", 10)]
    # solved under the 0.9-from-episode-1 rule, not under the stochastic one: the stochastic one scores it
    assert dips_early.stochastic_rule and dips_early.solved_at == {0.8: None, 0.9: 1}
    assert dips_early.solved is None and not dips_early.counts()
    assert dips_early.mean_depth_before_solved == pytest.approx(dips_early.mean_depth)  # never solved: all episodes
    # even per episode (not only the episodes bsuite logs), < 0.8 before episode 100 does not count
    every = {(run.variant, run.size): run for run in scaling["load_runs"]([out], every_episode=True)}
    assert every[("deep_sea_stochastic", 10)].solved is None
    assert every[("deep_sea_stochastic", 12)].solved == 126  # first episode with 100/e < 0.8
    late = by_key[("deep_sea_stochastic", 12)]
    assert late.solved_at == {0.8: 140, 0.9: 120} and late.counts()
    assert late.mean_depth_before_solved == pytest.approx((100 + 39 * 12) / 139)
    assert by_key[("deep_sea (slip only)", 10)].solved_at == {0.8: 100, 0.9: 25}

    part = [run for run in runs if run.variant == "deep_sea_stochastic"]
    assert scaling["scores"](part, [10, 12]) == {0: 0.5}  # bsuite's stochastic rule
    assert scaling["scores"](part, [10, 12], 0.9) == {0: 1.0}  # the alternative rule would count both

    text = tmp_path / "scaling.md"
    assert scaling["main"]([str(out), "--sizes", "10", "12", "--text", str(text)]) == 0
    report = text.read_text()
    assert "## Score: deep_sea (bsuite rule < 0.9 from episode 1; alt < 0.8 from episode 1)" in report
    assert "## Score: deep_sea_stochastic (bsuite rule < 0.8 from episode 100; alt < 0.9 from episode 1)" in report
    sections = {part.split("\n", 1)[0]: part for part in report.split("\n## ")}
    score_rows = {
        title.split(" (bsuite rule")[0]: part.splitlines()[-1] for title, part in sections.items() if "Score" in title
    }
    assert score_rows == {
        "Score: deep_sea": "| su | 1 of 2 (10) | 1 | 0.500 [0.500] | 0.500 [0.500] | 1/1 | - | 0.03 |",
        "Score: deep_sea_stochastic": "| su | 2 of 2 (10, 12) | 2 | 0.500 [0.500] | 1.000 [1.000] | 1/2 | - | 0.06 |",
        "Score: deep_sea (slip only)": "| su | 1 of 2 (10) | 1 | 0.500 [0.500] | 0.500 [0.500] | 1/1 | - | 0.03 |",
    }
    stochastic_table = sections["su: deep_sea_stochastic"]
    assert "| 10 | 1 | not solved | not solved | 1 | 0/1 |" in stochastic_table
    assert "| 12 | 1 | 140 | 140 | 120 | 1/1 |" in stochastic_table
    assert report.index("## su: deep_sea\n") < report.index("## su: deep_sea_stochastic")


def test_markers_of_stochastic_runs(tmp_path: Path, scaling: dict) -> None:
    """Without results.csv, the markers of folders with more env kwargs than size are read (kwargs from the command)."""
    out = tmp_path / "sweep"
    specs = [
        (EnvSpec.parse("DeepSea-v0@size=20,deterministic=False"), 0),
        (EnvSpec.parse("DeepSea-v0@size=12,deterministic=False,reward_noise=False"), 1),
        (EnvSpec.parse("DeepSea-v0@size=14"), 0),
    ]
    for index, (env, seed) in enumerate(specs):
        spec = RunSpec("su", env, seed, 10_000 * env.kwargs["size"], 0, 1, None, out)
        row = write_run(out, "su", env.kwargs["size"], seed, [1] * 9 + [0] * 91, kwargs=env.kwargs)
        assert Path(row["run_dir"]) == spec.run_dir  # the harness's folder
        command = spec.command(1)
        if index == 1:  # no --env-kwargs in the command: the folder name is parsed
            position = command.index("--env-kwargs")
            command = command[:position] + command[position + 1 + len(env.kwargs) :]
        (spec.run_dir / "result.json").write_text(json.dumps(dict(wall_clock_s=5.0, command=command)))
    assert (out / "logs" / "su" / "DeepSea-v0_size20_deterministicFalse_1").is_dir()
    table = scaling["rows_from_markers"](out)
    assert sorted(map(json.loads, table["env_kwargs"]), key=str) == sorted((env.kwargs for env, _ in specs), key=str)
    runs = {run.size: run for run in scaling["load_runs"]([out])}
    assert (runs[20].variant, runs[20].seed, runs[20].budget_episodes, runs[20].wall_clock_s) == (
        "deep_sea_stochastic",
        0,
        10_000,
        5.0,
    )
    assert (runs[12].variant, runs[12].seed) == ("deep_sea (slip only)", 1)
    assert runs[14].variant == "deep_sea"
    assert runs[20].solved_at == {0.8: 100, 0.9: 12} and runs[14].solved_at == {0.9: 12, 0.8: 12}


def test_sizes_beyond_bsuite_have_their_own_budget(tmp_path: Path, scaling: dict) -> None:
    """N = 60 with a 20k-episode budget, solved at ~15,000 episodes: solved in the per-N table, not in the score."""
    out = tmp_path / "sweep"
    late = [1] * 13_499 + [0] * 6_501  # running fraction < 0.9 from episode 14,999 on
    rows = [
        write_run(out, "su", 10, 0, [1] * 9 + [0] * 5),
        write_run(out, "su", 60, 0, late, budget_episodes=20_000, treasure=[1 - flag for flag in late]),
        # the same solve at N = 50 is past bsuite's 10,000 episodes, whatever the budget
        write_run(out, "su", 50, 0, late, budget_episodes=20_000),
    ]
    pd.DataFrame(rows).to_csv(out / "results.csv", index=False)
    runs = {run.size: run for run in scaling["load_runs"]([out], every_episode=True)}
    beyond = runs[60]
    assert beyond.beyond_bsuite and beyond.budget_episodes == 20_000
    assert beyond.solved == 14_999 and beyond.counts()
    assert beyond.treasure_rate == pytest.approx(6_501 / 20_000)
    assert beyond.first_treasure == 13_500 and runs[10].first_treasure is None  # N = 10 has no treasure column
    assert runs[50].budget_episodes == 10_000 and runs[50].solved is None and not runs[50].counts()
    # bsuite's score: N = 10 of the 21 sizes; N = 60 does not enter it
    assert scaling["scores"](list(runs.values()), list(scaling["BSUITE_SIZES"])) == {0: pytest.approx(1 / 21)}

    text = tmp_path / "scaling.md"
    assert scaling["main"]([str(out), "--every-episode", "--text", str(text)]) == 0
    report = text.read_text()
    assert "| su | 2 of 21 (10, 50); beyond bsuite's sweep (not scored): 60 | 3 | 0.048 [0.048] |" in report
    row_60 = next(line for line in report.splitlines() if line.startswith("| 60 |"))
    assert row_60.startswith("| 60 | 1 | 14999 | 14999 | 16874 | 1/1 |")  # alt: 0.8 from episode 1
    assert "| 0.325 | 13500 |" in row_60 and "beyond bsuite's sweep: own budget (20,000 episodes), not scored |" in row_60
    assert next(line for line in report.splitlines() if line.startswith("| 50 |")).startswith("| 50 | 1 | not solved |")
    # named in --sizes, it is scored (within its own budget)
    assert scaling["scores"](list(runs.values()), [10, 60]) == {0: 1.0}


def test_plot_both_variants(tmp_path: Path, scaling: dict) -> None:
    """Colour per algorithm, marker and line style per variant, x axis up to the largest N."""
    out = tmp_path / "sweep"
    rows = []
    for algo in ("su", "bdqn"):
        for size in (10, 12, 120):
            bad = [1] * 100 + [0] * 100
            rows.append(write_run(out, algo, size, 0, bad, depth=[1] * 200, budget_episodes=20_000))
            rows.append(write_run(out, algo, size, 0, bad, depth=[2] * 200, kwargs={"deterministic": False}))
    pd.DataFrame(rows).to_csv(out / "results.csv", index=False)
    runs = scaling["load_runs"]([out])
    png = tmp_path / "scaling.png"
    fig = scaling["plot"](runs, png)
    assert png.stat().st_size > 10_000
    ax, ax_depth = fig.axes
    lines = {line.get_label(): line for line in ax.get_lines()}
    medians = {label: lines[f"{label} (median)"] for label in ("su, deep_sea", "su, deep_sea_stochastic", "bdqn, deep_sea")}
    assert medians["su, deep_sea"].get_color() == medians["su, deep_sea_stochastic"].get_color()
    assert medians["su, deep_sea"].get_color() != medians["bdqn, deep_sea"].get_color()
    assert medians["su, deep_sea"].get_marker() != medians["su, deep_sea_stochastic"].get_marker()
    assert medians["su, deep_sea"].get_linestyle() != medians["su, deep_sea_stochastic"].get_linestyle()
    assert list(medians["su, deep_sea"].get_xdata()) == [10, 12, 120]
    # each variant by its bsuite rule: 100/120 < 0.9 (deep_sea), 100/140 < 0.8 (deep_sea_stochastic)
    assert list(medians["su, deep_sea"].get_ydata()) == [120, 120, 120]
    assert list(medians["su, deep_sea_stochastic"].get_ydata()) == [140, 140, 140]
    assert 120 in ax.get_xticks() and ax.get_xlim()[1] >= 120
    assert {"$2^N + 100$ (bsuite's limit)", "10,000 episodes (bsuite)"} <= set(lines)
    assert {text.get_text() for text in ax.texts} == {"budget 10,000", "budget 20,000"}  # the N = 120 runs' budgets
    depth = {line.get_label(): line for line in ax_depth.get_lines()}
    assert list(depth["su, deep_sea"].get_ydata()) == [1, 1, 1]
    assert list(depth["su, deep_sea_stochastic"].get_ydata()) == [2, 2, 2]


def csv_row(size: int, seed: int, solve_09: float, solve_08: float, episodes: int, **columns: object) -> dict:
    """A results.csv row of a finished run whose Monitor log is gone (e.g. a committed sweep, logs/ gitignored)."""
    kwargs = {"size": size, **columns.pop("kwargs", {})}  # type: ignore[dict-item]
    env = EnvSpec("DeepSea-v0", tuple(kwargs.items()))
    row = dict(
        algo="su", env=env.label, env_id="DeepSea-v0", env_kwargs=json.dumps(env.kwargs), seed=seed,
        budget=10_000 * size, episodes=episodes, wall_clock_s=3.0 * size, bad_episode_fraction=0.7,
        treasures=episodes // 4, mean_diagonal_depth=size / 4, status="done",
        run_dir=f"/elsewhere/logs/su/{env.tag}_{seed + 1}",
    )  # fmt: skip
    row |= {"episodes_to_solve_0.8": solve_08, "episodes_to_solve_0.9": solve_09}
    return row | columns


def test_runs_without_monitor_log_from_results_csv(tmp_path: Path, scaling: dict, capsys: pytest.CaptureFixture[str]) -> None:
    """No Monitor log: the run comes from its results.csv row; a stochastic-rule solve that needs the log is n/a."""
    out = tmp_path / "sweep"
    nan = math.nan
    sto = {"kwargs": {"deterministic": False}}
    rows = [
        # deterministic: the harness's solve times (every episode), as they are
        csv_row(10, 0, 37, 44, 50),
        csv_row(12, 0, nan, nan, 3_000),  # never solved
        csv_row(10, 1, 150, 160, 200, budget=1_000),  # solved past its budget (100 episodes): not looked at
        # stochastic: bsuite's rule is < 0.8 from episode 100
        csv_row(10, 0, 38, 61, 100, **sto),  # 0.8 first met at 61: the first time from 100 on needs the log
        csv_row(12, 0, 120, 140, 200, **sto),  # 0.8 first met at 140 (>= 100): that is the rule's solve
        csv_row(14, 0, 300, nan, 400, **sto),  # never below 0.8: never solved under the rule either
    ]
    # a run of the same folder with its Monitor log: bsuite's logged episodes (11 -> 12), depth before solved known
    rows.append(write_run(out, "su", 14, 0, [1] * 9 + [0] * 5, depth=[1] * 9 + [14] * 5))
    pd.DataFrame(rows).to_csv(out / "results.csv", index=False)

    runs = scaling["load_runs"]([out])
    assert "sweep/results.csv: 6 of 7 DeepSea runs read from results.csv without a monitor log" in capsys.readouterr().err
    by_key = {(run.variant, run.size, run.seed): run for run in runs}
    det = by_key[("deep_sea", 10, 0)]
    assert det.from_results_csv and not det.unavailable and det.solved_at == {0.9: 37, 0.8: 44}
    assert (det.episodes, det.budget_episodes, det.wall_clock_s) == (50, 10_000, 30.0)
    assert det.mean_depth == 2.5 and det.treasure_rate == pytest.approx(12 / 50)
    assert math.isnan(det.mean_depth_before_solved) and det.counts()
    assert by_key[("deep_sea", 12, 0)].solved_at == {0.9: None, 0.8: None}
    past = by_key[("deep_sea", 10, 1)]
    assert past.budget_episodes == 100 and past.solved_at == {0.9: None, 0.8: None} and not past.counts()
    with_log = by_key[("deep_sea", 14, 0)]
    assert not with_log.from_results_csv and with_log.solved_at == {0.9: 12, 0.8: 12}
    assert with_log.mean_depth_before_solved == pytest.approx((9 + 2 * 14) / 11)

    # a stochastic run is not scored by the deterministic rule's numbers: its bsuite-rule solve is unknown
    early = by_key[("deep_sea_stochastic", 10, 0)]
    assert early.stochastic_rule and early.rule.min_episode == 100
    assert early.unavailable == {0.8} and not early.known() and early.known(0.9)
    assert early.solved_at == {0.9: 38} and early.solved is None and not early.counts()
    assert early.counts(0.9)  # the alternative rule (0.9 from episode 1) is known
    assert by_key[("deep_sea_stochastic", 12, 0)].solved_at == {0.8: 140, 0.9: 120}
    assert by_key[("deep_sea_stochastic", 14, 0)].solved_at == {0.8: None, 0.9: 300}
    stochastic = [run for run in runs if run.stochastic_rule]
    assert scaling["scores"](stochastic, [10, 12, 14]) == {0: pytest.approx(1 / 3)}  # the n/a run: a failure
    assert math.isnan(scaling["median_of"]([early]))
    # --every-episode: the same numbers from results.csv
    every = {(r.variant, r.size, r.seed): r for r in scaling["load_runs"]([out], every_episode=True)}
    assert every[("deep_sea", 10, 0)].solved_at == {0.9: 37, 0.8: 44}
    assert every[("deep_sea", 14, 0)].solved_at == {0.9: 11, 0.8: 12}

    text = tmp_path / "scaling.md"
    png = tmp_path / "scaling.png"
    argv = [str(out), "--sizes", "10", "12", "14", "--text", str(text), "--png", str(png)]
    assert scaling["main"](argv) == 0
    assert png.stat().st_size > 10_000
    report = text.read_text()
    flat = " ".join(report.split())
    assert "6 of 7 runs had no Monitor log and were read from results.csv" in flat
    assert "taken over every episode (not only the episodes bsuite logs, so never later)" in flat
    assert "1 of them have a rule from a later episode whose solve needs the log" in flat
    sections = {part.split("\n", 1)[0]: part for part in report.split("\n## ")}
    score = sections["Score: deep_sea_stochastic (bsuite rule < 0.8 from episode 100; alt < 0.9 from episode 1)"]
    assert (
        "| su | 3 of 3 (10, 12, 14) | 3 | 0.333 [0.333] (lower bound: 1 n/a without a monitor log, counted as failures)"
        " | 1.000 [1.000] | 1/3 (1 n/a) |" in score
    )
    table = sections["su: deep_sea_stochastic"]
    assert (
        "| 10 | 1 | n/a | n/a | 38 | 0/1 | 2.50 | - | 0.250 | - | 100 | 30 | 1 of 1 from results.csv (no monitor log) |"
        in table
    )
    assert "| 12 | 1 | 140 | 140 | 120 | 1/1 |" in table
    det_table = sections["su: deep_sea"]
    assert "| 10 | 2 | not solved | 37, not solved | 44, not solved | 1/2 | 2.50 | - |" in det_table
    assert det_table.splitlines()[-1].startswith("| 14 | 1 | 12 | 12 | 12 | 1/1 | 5.64 | 3.36 |")
    assert "results.csv" not in det_table.splitlines()[-1]  # the run with its log

    # nothing to stand in: no Monitor log and no results.csv row (a marker only), or a row without 'episodes'
    marker_only = tmp_path / "running"
    run_dir = marker_only / "logs" / "su" / "DeepSea-v0_size10_1"
    run_dir.mkdir(parents=True)
    (run_dir / "result.json").write_text(json.dumps(dict(wall_clock_s=1.0, command=["--env-kwargs", "size:10"])))
    with pytest.raises(FileNotFoundError, match=r"no 0\.monitor\.csv for su"):
        scaling["load_runs"]([marker_only])
    bare = tmp_path / "bare"
    bare.mkdir()
    pd.DataFrame([{k: v for k, v in csv_row(10, 0, 37, 44, 50).items() if k != "episodes"}]).to_csv(
        bare / "results.csv", index=False
    )
    with pytest.raises(FileNotFoundError, match="no 'episodes'"):
        scaling["load_runs"]([bare])
