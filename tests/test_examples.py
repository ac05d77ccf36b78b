"""The example scripts stay in sync with the presets, run, and print reproducible evaluations."""

import importlib.util
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch as th
import yaml

ROOT = Path(__file__).resolve().parents[1]
#: progress points at which learning-rate schedules are compared
PROGRESS = (1.0, 0.75, 0.5, 0.25, 0.0)


def load_example():
    spec = importlib.util.spec_from_file_location("compare_dqn", ROOT / "examples" / "compare_dqn.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def comparable(settings: dict) -> dict:
    """Schedules (the zoo's ``lin_<value>`` strings, or callables) become their values over the run."""
    from rl_zoo3.utils import linear_schedule

    result = dict(settings)
    for key, value in settings.items():
        if isinstance(value, str) and value.startswith("lin_"):
            value = linear_schedule(value.removeprefix("lin_"))
        if callable(value) and not isinstance(value, type):
            result[key] = ("schedule", tuple(round(float(value(p)), 12) for p in PROGRESS))
    return result


def preset(path: Path, env_id: str) -> tuple[dict, int]:
    section = dict(yaml.safe_load(path.read_text())[env_id])
    n_timesteps = int(section.pop("n_timesteps"))
    section.pop("policy")
    section["policy_kwargs"] = eval(section["policy_kwargs"], {"th": th, "dict": dict})
    return comparable(section), n_timesteps


def test_example_settings_equal_the_presets():
    import rl_zoo3

    example = load_example()
    bdqn, n_bdqn = preset(ROOT / "hyperparams" / "bdqn.yml", example.ENV_ID)
    dqn, n_dqn = preset(Path(rl_zoo3.__file__).parent / "hyperparams" / "dqn.yml", example.ENV_ID)
    assert bdqn == comparable(example.BDQN_KWARGS)
    assert dqn == comparable(example.DQN_KWARGS)
    # Both train for BDQN's budget, at least the zoo DQN preset's own
    assert n_bdqn == example.N_TIMESTEPS >= n_dqn


def run_example(cwd: Path, *args: str) -> list[str]:
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "compare_dqn.py"), "--eval-episodes", "3", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )
    assert result.returncode == 0, result.stderr
    return [line for line in result.stdout.splitlines() if "evaluation return" in line]


def test_compare_script_runs_and_evaluates_reproducibly(tmp_path):
    seeds = ("--seeds", "3", "4")
    trained = run_example(tmp_path, "--n-timesteps", "1200", *seeds, "--save", str(tmp_path / "models"))
    runs, summaries = trained[:4], trained[4:]
    assert [line.split(":")[0] for line in runs] == ["BDQN  CartPole-v1"] * 2 + ["DQN   CartPole-v1"] * 2
    assert ["(seed 3, " in line for line in runs] == [True, False, True, False]
    assert all("over 3 episodes (seed " in line for line in runs)
    # per algorithm, the median and range of the seeds' mean returns
    for summary, pair in zip(summaries, (runs[:2], runs[2:]), strict=True):
        means = sorted(float(line.split("evaluation return")[1].split("+/-")[0]) for line in pair)
        spread = f"[min {means[0]:.1f}, max {means[1]:.1f}]"
        assert summary.endswith(f"median evaluation return {np.median(means):6.1f} {spread} over seeds 3 4")
    # The evaluation env is seeded: evaluating the saved models again prints the same lines
    assert run_example(tmp_path, "--load", str(tmp_path / "models"), *seeds) == trained


EXAMPLES = ROOT / "examples"

#: Each script's own flags for a run of a few seconds, and a line its output must contain. Every
#: ``examples/*.py`` must have an entry: ``test_every_example_runs`` finds the scripts by glob.
MINIATURE_RUNS: dict[str, tuple[list[str], str]] = {
    "compare_dqn.py": (["--algos", "bdqn", "--n-timesteps", "300", "--eval-episodes", "1"], "evaluation return"),
    "deep_sea_exploration.py": (["--size", "4", "--episodes", "10"], "treasures in 10 episodes"),
    "custom_env_vecenv.py": (["--timesteps", "1200", "--length", "4", "--eval-episodes", "1"], "evaluation return"),
    "save_load_enjoy.py": (["--timesteps", "1100", "--episodes", "1", "--save-dir", "models"], "identical: True"),
    "atari_gpu.py": (
        # Breakout: short random games, so that the evaluation game ends quickly
        [
            *("--env", "BreakoutNoFrameskip-v4", "--algos", "bdqn", "su", "--timesteps", "100"),
            *("--buffer-size", "200", "--learning-starts", "64", "--eval-episodes", "1", "--device", "cpu"),
        ],
        "evaluation score",
    ),
}


@pytest.mark.parametrize("script", sorted(EXAMPLES.glob("*.py")), ids=lambda path: path.name)
def test_every_example_runs(script: Path, tmp_path, monkeypatch, capsys):
    assert script.name in MINIATURE_RUNS, (
        f"examples/{script.name} has no miniature run: add its flags for a run of a few seconds to "
        "MINIATURE_RUNS in tests/test_examples.py"
    )
    args, expected = MINIATURE_RUNS[script.name]
    monkeypatch.chdir(tmp_path)  # files the script writes land in tmp_path
    monkeypatch.setattr(sys, "argv", [str(script), *args])
    runpy.run_path(str(script), run_name="__main__")
    output = capsys.readouterr().out
    assert expected in output, f"examples/{script.name} {' '.join(args)} printed:\n{output}"


def kwargs_from_yml(path: Path, section: str) -> dict:
    """A preset section as constructor kwargs: strings evaluated / imported as the zoo does, lists as tuples."""
    from rl_zoo3.utils import get_class_by_name

    kwargs = dict(yaml.safe_load(path.read_text())[section])
    for key in ("n_timesteps", "policy", "monitor_kwargs", "env_wrapper", "frame_stack"):
        kwargs.pop(key, None)
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = eval(kwargs["policy_kwargs"], {"th": th, "dict": dict})
    if "replay_buffer_class" in kwargs:
        kwargs["replay_buffer_class"] = get_class_by_name(kwargs["replay_buffer_class"])
    return as_tuples(kwargs)


def as_tuples(value):
    if isinstance(value, dict):
        return {key: as_tuples(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return tuple(as_tuples(item) for item in value)
    return value


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(name.removesuffix(".py"), EXAMPLES / name)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: (script, its settings, the yml file, the section) for every example that copies a preset
COPIED_PRESETS = [
    ("deep_sea_exploration.py", "SU_KWARGS", "hyperparams/su.yml", "DeepSea-v0"),
    ("deep_sea_exploration.py", "BDQN_KWARGS", "hyperparams/bdqn.yml", "DeepSea-v0"),
    ("deep_sea_exploration.py", "DQN_KWARGS", "benchmarks/hyperparams/dqn.yml", "DeepSea-v0"),
    ("save_load_enjoy.py", "BDQN_KWARGS", "hyperparams/bdqn.yml", "CartPole-v1"),
    ("save_load_enjoy.py", "SU_KWARGS", "hyperparams/su.yml", "CartPole-v1"),
    ("atari_gpu.py", "BDQN_KWARGS", "hyperparams/bdqn.yml", "atari"),
    ("atari_gpu.py", "SU_KWARGS", "hyperparams/su.yml", "atari"),
]


@pytest.mark.parametrize(("script", "attribute", "yml", "section"), COPIED_PRESETS, ids=lambda x: str(x))
def test_example_copies_the_preset(script, attribute, yml, section):
    settings = as_tuples(getattr(load_script(script), attribute))
    expected = kwargs_from_yml(ROOT / yml, section)
    differences = {
        key: (settings.get(key, "<absent>"), expected.get(key, "<absent>"))
        for key in sorted(settings.keys() | expected.keys())
        if settings.get(key, "<absent>") != expected.get(key, "<absent>")
    }
    assert not differences, (
        f"examples/{script} {attribute} differs from {yml} [{section}] (key: (example, yml)): {differences}"
    )
