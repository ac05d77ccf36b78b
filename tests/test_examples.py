"""The example scripts stay in sync with the presets and run."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import torch as th
import yaml

ROOT = Path(__file__).resolve().parents[1]


def load_example():
    spec = importlib.util.spec_from_file_location("compare_dqn", ROOT / "examples" / "compare_dqn.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def preset(path: Path, env_id: str) -> tuple[dict, int]:
    section = dict(yaml.safe_load(path.read_text())[env_id])
    n_timesteps = int(section.pop("n_timesteps"))
    section.pop("policy")
    section["policy_kwargs"] = eval(section["policy_kwargs"], {"th": th, "dict": dict})
    return section, n_timesteps


def test_example_settings_equal_the_presets():
    import rl_zoo3

    example = load_example()
    bdqn, n_bdqn = preset(ROOT / "hyperparams" / "bdqn.yml", example.ENV_ID)
    dqn, n_dqn = preset(Path(rl_zoo3.__file__).parent / "hyperparams" / "dqn.yml", example.ENV_ID)
    assert bdqn == example.BDQN_KWARGS
    assert dqn == example.DQN_KWARGS
    assert n_bdqn == n_dqn == example.N_TIMESTEPS


def test_compare_script_runs(tmp_path):
    result = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "compare_dqn.py"), "--n-timesteps", "1200", "--eval-episodes", "2"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert "BDQN  CartPole-v1: evaluation return" in result.stdout
    assert "DQN   CartPole-v1: evaluation return" in result.stdout
