"""The example scripts stay in sync with the presets, run, and print reproducible evaluations."""

import importlib.util
import subprocess
import sys
from pathlib import Path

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
    trained = run_example(tmp_path, "--n-timesteps", "1200", "--seed", "3", "--save", str(tmp_path / "models"))
    assert [line.split(":")[0] for line in trained] == ["BDQN  CartPole-v1", "DQN   CartPole-v1"]
    assert all("over 3 episodes (seed 3, " in line for line in trained)
    # The evaluation env is seeded: evaluating the saved models again prints the same lines
    assert run_example(tmp_path, "--load", str(tmp_path / "models")) == trained
