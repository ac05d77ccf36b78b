"""rl-zoo3 integration: train.py / enjoy.py, -optimize, the Atari preset, DQN and DDQN through the same script."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rl_zoo3")

ROOT = Path(__file__).resolve().parent.parent

# Tiny BDQN periods so that a few hundred steps exercise training, resampling and posterior updates
FAST_BDQN = [
    "learning_starts:100",
    "sample_interval:50",
    "posterior_update_interval:200",
    "posterior_batch_size:200",
    "target_update_interval:100",
]


def run_script(script: str, *args: str, cwd: Path, timeout: int = 180) -> str:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    result = subprocess.run(
        [sys.executable, str(ROOT / script), *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-5000:]
    return output


COMMON = ["--num-threads", "1", "-f", "logs", "--verbose", "1", "--log-interval", "-2"]


def train(*args: str, cwd: Path) -> str:
    """``python train.py ...`` in a subprocess."""
    return run_script("train.py", *COMMON, *args, cwd=cwd)


@pytest.fixture
def train_in_process(tmp_path, monkeypatch, capsys):
    """``train_main(argv)``, the function behind train.py, in this process (saves the interpreter start-up)."""
    from sb3_bdqn.zoo import train_main

    monkeypatch.chdir(tmp_path)

    def run(*args: str) -> str:
        capsys.readouterr()
        train_main([*COMMON, *args])
        captured = capsys.readouterr()
        return captured.out + captured.err

    return run


def _in_process(run):
    def train(*args: str, cwd: Path) -> str:
        return run(*args)

    return train


def test_train_bdqn_cartpole_load_and_enjoy(tmp_path):
    from sb3_bdqn import BDQN

    output = train(
        "--algo", "bdqn", "--env", "CartPole-v1", "-n", "400", "--seed", "3",
        "--eval-freq", "400", "--eval-episodes", "2", "--save-freq", "200", "-tb", "tb",
        "-params", *FAST_BDQN,
        cwd=tmp_path,
    )  # fmt: skip
    # Without -conf, the project's hyperparams/bdqn.yml is used
    assert "bdqn.yml" in output
    run_dir = tmp_path / "logs" / "bdqn" / "CartPole-v1_1"
    model = BDQN.load(run_dir / "CartPole-v1.zip", buffer_size=1)
    assert model.num_timesteps == 400
    assert model.n_posterior_updates >= 1
    assert model.seed == 3
    assert (run_dir / "evaluations.npz").is_file()
    assert (run_dir / "rl_model_200_steps.zip").is_file()
    assert list((tmp_path / "tb" / "CartPole-v1").glob("BDQN_1/events.out.tfevents.*"))
    config = yaml.safe_load(
        (run_dir / "CartPole-v1" / "config.yml").read_text().replace("!!python/object/apply:collections.OrderedDict", "")
    )
    assert config is not None

    obs = np.zeros((1, 4), dtype=np.float32)
    assert model.predict(obs, deterministic=True)[0].shape == (1,)

    output = run_script(
        "enjoy.py", "--algo", "bdqn", "--env", "CartPole-v1", "-f", "logs", "--no-render", "-n", "150",
        "--action-mode", "mean",
        cwd=tmp_path,
    )  # fmt: skip
    assert "BDQN action mode: mean" in output
    assert "Episode Reward" in output


def test_enjoy_thompson_resamples(tmp_path, monkeypatch, capsys):
    import rl_zoo3.utils

    from sb3_bdqn import BDQN
    from sb3_bdqn.zoo import enjoy_main

    model = BDQN("MlpPolicy", "CartPole-v1", buffer_size=100, learning_starts=10, seed=0)
    model.learn(60)
    run_dir = tmp_path / "logs" / "bdqn" / "CartPole-v1_1"
    (run_dir / "CartPole-v1").mkdir(parents=True)
    model.save(run_dir / "CartPole-v1.zip")
    calls = []
    monkeypatch.setattr(BDQN, "resample_weights", lambda self, indices=None: calls.append(indices))
    monkeypatch.chdir(tmp_path)
    enjoy_main(
        ["--algo", "bdqn", "--env", "CartPole-v1", "-f", "logs", "--no-render", "-n", "100", "--action-mode", "thompson"]
    )
    output = capsys.readouterr().out
    assert "BDQN action mode: thompson" in output
    n_episodes = output.count("Episode Reward")
    assert n_episodes >= 1 and len(calls) >= n_episodes  # one new draw at each episode start
    assert rl_zoo3.utils.ALGOS["bdqn"] is BDQN  # the inference loader is removed afterwards


def test_optimize_bdqn_and_trial_id(tmp_path, train_in_process):
    train = _in_process(train_in_process)
    storage = "optuna.log"
    output = train(
        "--algo", "bdqn", "--env", "CartPole-v1", "-optimize", "--n-trials", "2", "-n", "600",
        "--n-startup-trials", "2", "--eval-episodes", "2", "--no-optim-plots", "--seed", "0",
        "--storage", storage, "--study-name", "bdqn-test",
        cwd=tmp_path,
    )  # fmt: skip
    assert "Number of finished trials:  2" in output
    # --trial-id goes through the converter (trial 1: the zoo skips the study when trial_id is 0, a falsy value)
    output = train(
        "--algo", "bdqn", "--env", "CartPole-v1", "-n", "200", "--eval-freq", "-1",
        "--storage", storage, "--study-name", "bdqn-test", "--trial-id", "1", "-params", "learning_starts:50",
        cwd=tmp_path,
    )  # fmt: skip
    assert "Loading from Optuna study" in output
    assert list((tmp_path / "logs" / "bdqn").glob("CartPole-v1_*/CartPole-v1.zip"))


def test_sampler_gives_bdqn_arguments():
    optuna = pytest.importorskip("optuna")
    import gymnasium as gym

    from sb3_bdqn import BDQN
    from sb3_bdqn.hyperparams_opt import NET_ARCHS, sample_bdqn_params

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for _ in range(5):
        trial = study.ask()
        model = BDQN("MlpPolicy", gym.make("CartPole-v1"), buffer_size=100, **sample_bdqn_params(trial, 0, 1, {}))
        raw = trial.params
        assert model.gamma == pytest.approx(1 - raw["one_minus_gamma"])
        assert model.batch_size == 2 ** raw["batch_size_pow"]
        assert model.train_freq.frequency == raw["train_freq"]
        assert model.gradient_steps == max(raw["train_freq"] // raw["subsample_steps"], 1)
        assert model.policy.blr_head.features_dim == NET_ARCHS[raw["net_arch"]][-1]
        for name in ("prior_variance", "noise_variance", "covariance_scale", "sample_interval", "posterior_batch_size"):
            assert getattr(model, name) == raw[name]
        study.tell(trial, 0.0)


def test_atari_preset_pong(tmp_path, train_in_process):
    train = _in_process(train_in_process)
    output = train(
        "--algo", "bdqn", "--env", "PongNoFrameskip-v4", "-n", "300", "--eval-freq", "-1", "--seed", "0",
        "-params", "buffer_size:1000", "learning_starts:100", "sample_interval:100",
        "posterior_update_interval:250", "posterior_batch_size:100",
        cwd=tmp_path,
    )  # fmt: skip
    # The `atari` section: AtariWrapper + 4 stacked frames, Nature CNN, memory-optimised buffer, RMSProp 0.0025
    assert "Stacking 4 frames" in output
    from sb3_bdqn import BDQN

    model = BDQN.load(tmp_path / "logs" / "bdqn" / "PongNoFrameskip-v4_1" / "PongNoFrameskip-v4.zip", buffer_size=1)
    assert model.observation_space.shape == (4, 84, 84)
    assert model.policy.blr_head.features_dim == 512
    assert model.n_posterior_updates == 1
    assert isinstance(model.policy.optimizer, __import__("torch").optim.RMSprop)
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(0.0025)
    assert model.target_update_interval == 10_000 and model.sample_interval == 100
    assert model.optimize_memory_usage


@pytest.mark.parametrize("algo", ["dqn", "ddqn"])
def test_zoo_algos_through_same_script(tmp_path, train_in_process, algo):
    train = _in_process(train_in_process)
    output = train("--algo", algo, "--env", "CartPole-v1", "-n", "300", "--eval-freq", "-1", "-params", "learning_starts:100",
                   cwd=tmp_path)  # fmt: skip
    zoo_dqn = str(Path("rl_zoo3") / "hyperparams" / "dqn.yml")
    if algo == "dqn":
        assert zoo_dqn in output  # the zoo's own presets
    else:
        assert "ddqn.yml" in output
    assert (tmp_path / "logs" / algo / "CartPole-v1_1" / "CartPole-v1.zip").is_file()


def test_minatar_presets_bdqn_and_dqn(tmp_path, train_in_process):
    train = _in_process(train_in_process)
    for algo in ("bdqn", "dqn"):
        output = train(
            "--algo", algo, "--env", "MinAtar/Breakout-v1", "-n", "300", "--eval-freq", "300", "--eval-episodes", "2",
            "-params", "learning_starts:100", *(FAST_BDQN if algo == "bdqn" else []),
            cwd=tmp_path,
        )  # fmt: skip
        assert str(Path("hyperparams") / f"{algo}.yml") in output
        assert "VecTransposeImage" not in output
        assert (tmp_path / "logs" / algo / "MinAtar-Breakout-v1_1" / "MinAtar-Breakout-v1.zip").is_file()


def test_register_and_conf_resolution():
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
    from rl_zoo3.utils import ALGOS

    from sb3_bdqn import BDQN
    from sb3_bdqn.ddqn import DDQN
    from sb3_bdqn.zoo import _with_default_conf, default_conf_file, hyperparams_file, register_algos

    assert register_algos(strict=True) == ["bdqn", "ddqn"]
    assert register_algos(strict=True) == ["bdqn", "ddqn"]  # idempotent
    assert ALGOS["bdqn"] is BDQN and ALGOS["ddqn"] is DDQN
    assert "bdqn" in HYPERPARAMS_SAMPLER and "bdqn" in HYPERPARAMS_CONVERTER
    assert HYPERPARAMS_SAMPLER["ddqn"] is HYPERPARAMS_SAMPLER["dqn"]

    bdqn_yml = hyperparams_file("bdqn")
    assert bdqn_yml is not None and bdqn_yml.name == "bdqn.yml"
    assert default_conf_file("bdqn", "CartPole-v1") == bdqn_yml
    assert default_conf_file("dqn", "CartPole-v1") is None  # the zoo's dqn.yml
    assert default_conf_file("dqn", "MinAtar/Breakout-v1") == hyperparams_file("dqn")
    assert default_conf_file("ppo", "CartPole-v1") is None
    argv = _with_default_conf(["--algo", "bdqn", "--env", "CartPole-v1"])
    assert argv[-2:] == ["--conf-file", str(bdqn_yml)]
    # an explicit -conf wins (also abbreviated, as argparse allows)
    assert _with_default_conf(["--algo", "bdqn", "-conf", "x.yml"]) == ["--algo", "bdqn", "-conf", "x.yml"]
    assert _with_default_conf(["--algo", "bdqn", "--conf", "x.yml"]) == ["--algo", "bdqn", "--conf", "x.yml"]


def test_ddqn_presets_equal_dqn():
    import rl_zoo3

    from sb3_bdqn.zoo import hyperparams_file

    zoo_dqn = yaml.safe_load((Path(rl_zoo3.__file__).parent / "hyperparams" / "dqn.yml").read_text())
    project_dqn = yaml.safe_load(hyperparams_file("dqn").read_text())
    ddqn = yaml.safe_load(hyperparams_file("ddqn").read_text())
    assert ddqn == {**zoo_dqn, **project_dqn}


def test_minatar_wrapper_and_cnn():
    import gymnasium as gym
    import torch as th
    from minatar.gym import register_envs

    from sb3_bdqn.zoo_utils import MinAtarCNN, MinAtarWrapper

    if "MinAtar/Breakout-v1" not in gym.envs.registry:
        register_envs()
    env = MinAtarWrapper(gym.make("MinAtar/Breakout-v1"))
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.uint8 and obs.shape == (4, 10, 10) and env.observation_space.contains(obs)
    cnn = MinAtarCNN(env.observation_space)
    assert cnn(th.as_tensor(obs[None]).float()).shape == (1, 128)
