"""rl-zoo3 integration: train.py / enjoy.py, -optimize, the Atari preset, DQN and DDQN through the same script."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch as th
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


def test_thompson_mode_redraws_each_env_at_its_episode_start(tmp_path):
    from sb3_bdqn import BDQN
    from sb3_bdqn.zoo.enjoy import _InferenceLoader

    BDQN("MlpPolicy", "CartPole-v1", buffer_size=100, learning_starts=10, seed=0).save(tmp_path / "model.zip")
    model = _InferenceLoader(BDQN, thompson_resample=True).load(tmp_path / "model.zip")
    head = model.policy.blr_head
    obs = np.zeros((3, 4), dtype=np.float32)
    model.predict(obs, episode_start=np.ones(3, dtype=bool))
    # trained with 1 env, played with 3: one draw per env
    assert head.thompson_weights.shape[0] == 3
    before = head.thompson_weights.clone()
    model.predict(obs, episode_start=np.array([False, True, False]))
    changed = (head.thompson_weights != before).flatten(1).any(dim=1).tolist()
    assert changed == [False, True, False]  # only env 1 started an episode
    before = head.thompson_weights.clone()
    model.predict(obs, episode_start=np.array([True, False, True]))
    assert (head.thompson_weights != before).flatten(1).any(dim=1).tolist() == [True, False, True]
    before = head.thompson_weights.clone()
    model.predict(obs, episode_start=np.ones(3, dtype=bool), deterministic=True)  # mean mode: no draw
    assert th.equal(head.thompson_weights, before)
    # env i acts on its own draw i
    obs = np.random.default_rng(0).normal(size=(3, 4)).astype(np.float32)
    with th.no_grad():
        features = model.policy.feature_net(th.as_tensor(obs))
        expected = [int((features[i] @ head.thompson_weights[i].T).argmax()) for i in range(3)]
        head.thompson_weights[1] *= -1  # make env 1's draw disagree with env 0's
        expected[1] = int((features[1] @ head.thompson_weights[1].T).argmax())
    assert model.predict(obs, episode_start=np.zeros(3, dtype=bool))[0].tolist() == expected
    assert len(set(expected)) > 1  # the check above can tell draws apart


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


def test_optuna_workers_share_one_sqlite_study(tmp_path):
    # Tuning across machines: every worker runs the same command against one Optuna storage (docs/guide/scaling.md)
    optuna = pytest.importorskip("optuna")
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    # Create the study once before the workers start, as Optuna's maintainers advise (optuna/optuna#1092): two
    # workers initialising a fresh database at once race on its schema (IntegrityError on alembic_version, seen
    # here in 1 of 5 tries). The zoo maximises the evaluation return and loads an existing study as it is.
    optuna_cli = Path(sys.executable).parent / "optuna"
    subprocess.run([str(optuna_cli), "create-study", "--storage", storage, "--study-name", "S", "--direction", "maximize"],
                   check=True, capture_output=True)  # fmt: skip
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    workers = []
    for worker in range(2):
        cwd = tmp_path / f"worker{worker}"
        cwd.mkdir()
        command = [
            sys.executable, str(ROOT / "train.py"), "--algo", "bdqn", "--env", "CartPole-v1", "-optimize",
            "--storage", storage, "--study-name", "S", "--n-trials", "1", "-n", "200", "--n-startup-trials", "2",
            "--pruner", "none", "--eval-episodes", "1", "--no-optim-plots", "--num-threads", "1", "--seed", str(worker),
        ]  # fmt: skip
        workers.append(
            subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        )
    outputs = [worker.communicate(timeout=300)[0] for worker in workers]
    for worker, output in zip(workers, outputs, strict=True):
        assert worker.returncode == 0, output[-3000:]
    study = optuna.load_study(study_name="S", storage=storage)
    complete = [trial for trial in study.trials if trial.state == optuna.trial.TrialState.COMPLETE]
    assert len(complete) == 2  # one trial from each worker, in the one study
    assert sorted(trial.number for trial in study.trials) == [0, 1]


def test_sampler_gives_bdqn_arguments():
    optuna = pytest.importorskip("optuna")
    import gymnasium as gym

    from sb3_bdqn import BDQN
    from sb3_bdqn.zoo.hyperparams_opt import NET_ARCHS, sample_bdqn_params

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    learned = set()
    for _ in range(5):
        trial = study.ask()
        model = BDQN("MlpPolicy", gym.make("CartPole-v1"), buffer_size=100, **sample_bdqn_params(trial, 0, 1, {}))
        raw = trial.params
        assert model.gamma == pytest.approx(1 - raw["one_minus_gamma"])
        assert model.batch_size == 2 ** raw["batch_size_pow"]
        assert model.train_freq.frequency == raw["train_freq"]
        assert model.gradient_steps == max(raw["train_freq"] // raw["subsample_steps"], 1)
        assert model.policy.blr_head.features_dim == NET_ARCHS[raw["net_arch"]][-1]
        for name in ("prior_variance", "covariance_scale", "sample_interval", "posterior_batch_size"):
            assert getattr(model, name) == raw[name]
        # a learned noise variance starts from the sampled value
        assert model.learns_noise_variance == raw["learn_noise_variance"]
        assert model.noise_variance_estimate == raw["noise_variance"]
        learned.add(raw["learn_noise_variance"])
        study.tell(trial, 0.0)
    assert learned == {False, True}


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
    # warm-up refreshes at learning_starts = 100 and 200 (doubling, below T_bayes), then T_bayes = 250
    assert model.n_posterior_updates == 3
    assert isinstance(model.policy.optimizer, __import__("torch").optim.RMSprop)
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(0.0025)
    assert model.target_update_interval == 10_000 and model.sample_interval == 100
    # memory-optimised storage that leaves ALE's 108k-frame truncations out of the samples (tests/test_buffers.py)
    from sb3_bdqn.common.buffers import TruncationAwareReplayBuffer

    assert model.optimize_memory_usage
    assert isinstance(model.replay_buffer, TruncationAwareReplayBuffer) and model.replay_buffer.skip_truncated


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


MINATAR_IDS = [f"MinAtar/{game}-v1" for game in ("Breakout", "SpaceInvaders", "Asterix", "Freeway", "Seaquest")]


def test_minatar_presets_have_a_time_limit():
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.monitor import Monitor

    from sb3_bdqn.common.wrappers import MinAtarWrapper
    from sb3_bdqn.zoo import hyperparams_file, register_envs

    register_envs("MinAtar/Breakout-v1")
    for algo in ("bdqn", "dqn", "ddqn"):
        presets = yaml.safe_load(hyperparams_file(algo).read_text())
        assert {key for key in presets if key.startswith("MinAtar/")} == set(MINATAR_IDS), algo
        for env_id in MINATAR_IDS:
            assert presets[env_id]["env_kwargs"] == {"max_episode_steps": 27000}, (algo, env_id)
    # Built the zoo's way (make_vec_env: gym.make(id, **env_kwargs), Monitor, then env_wrapper), the TimeLimit is
    # inside the Monitor, so truncated episodes are logged and counted by evaluate_policy
    env = make_vec_env("MinAtar/Breakout-v1", env_kwargs={"max_episode_steps": 27000}, wrapper_class=MinAtarWrapper)
    monitor = env.envs[0].env
    assert isinstance(monitor, Monitor) and isinstance(monitor.env, gym.wrappers.TimeLimit)
    assert monitor.env.spec.max_episode_steps == 27000


def test_preset_time_limit_truncates_training_and_evaluation(tmp_path, train_in_process):
    # The preset's env_kwargs (here overridden through -params, as a preset would set them, with a 5-step limit:
    # Breakout's shortest episode lasts 6 steps) reach both the training env and the evaluation env
    train = _in_process(train_in_process)
    train(
        "--algo", "dqn", "--env", "MinAtar/Breakout-v1", "-n", "200", "--eval-freq", "100", "--eval-episodes", "3",
        "-params", "learning_starts:100", "env_kwargs:dict(max_episode_steps=5)",
        cwd=tmp_path,
    )  # fmt: skip
    run_dir = tmp_path / "logs" / "dqn" / "MinAtar-Breakout-v1_1"
    lengths = np.loadtxt(run_dir / "0.monitor.csv", delimiter=",", skiprows=2, usecols=1)
    assert len(lengths) == 40 and (lengths == 5).all()  # every training episode truncated and logged
    with np.load(run_dir / "evaluations.npz") as evaluations:
        assert (evaluations["ep_lengths"] == 5).all()  # the zoo alone gives the evaluation env no time limit


def test_register_and_conf_resolution():
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
    from rl_zoo3.utils import ALGOS

    from sb3_bdqn import BDQN, DDQN, SU
    from sb3_bdqn.zoo import default_conf_file, hyperparams_file, register_algos
    from sb3_bdqn.zoo.train import _with_default_conf

    assert register_algos(strict=True) == ["bdqn", "su", "ddqn"]
    assert register_algos(strict=True) == ["bdqn", "su", "ddqn"]  # idempotent
    assert ALGOS["bdqn"] is BDQN and ALGOS["ddqn"] is DDQN and ALGOS["su"] is SU
    assert "bdqn" in HYPERPARAMS_SAMPLER and "bdqn" in HYPERPARAMS_CONVERTER
    assert "su" in HYPERPARAMS_SAMPLER and "su" in HYPERPARAMS_CONVERTER
    assert HYPERPARAMS_SAMPLER["ddqn"] is HYPERPARAMS_SAMPLER["dqn"]

    bdqn_yml = hyperparams_file("bdqn")
    assert bdqn_yml is not None and bdqn_yml.name == "bdqn.yml"
    assert default_conf_file("bdqn", "CartPole-v1") == bdqn_yml
    su_yml = hyperparams_file("su")
    assert su_yml is not None and su_yml.name == "su.yml"
    assert default_conf_file("su", "MountainCar-v0") == su_yml  # the project's file, also for envs it lacks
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

    from sb3_bdqn.common.torch_layers import MinAtarCNN
    from sb3_bdqn.common.wrappers import MinAtarWrapper

    if "MinAtar/Breakout-v1" not in gym.envs.registry:
        register_envs()
    env = MinAtarWrapper(gym.make("MinAtar/Breakout-v1"))
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.uint8 and obs.shape == (4, 10, 10) and env.observation_space.contains(obs)
    cnn = MinAtarCNN(env.observation_space)
    assert cnn(th.as_tensor(obs[None]).float()).shape == (1, 128)


# ---------------------------------------------------------------------------------------------------------------
# SU (Successor Uncertainties) in the zoo


def test_train_su_cartpole_and_enjoy_both_modes(tmp_path, monkeypatch, capsys):
    from sb3_bdqn import SU
    from sb3_bdqn.zoo import enjoy_main

    output = train(
        "--algo", "su", "--env", "CartPole-v1", "-n", "300", "--seed", "1", "--eval-freq", "300",
        "--eval-episodes", "2", "-params", "learning_starts:100",
        cwd=tmp_path,
    )  # fmt: skip
    # Without -conf, the project's hyperparams/su.yml is used (its CartPole-v1 section)
    assert str(Path("hyperparams") / "su.yml") in output
    run_dir = tmp_path / "logs" / "su" / "CartPole-v1_1"
    model = SU.load(run_dir / "CartPole-v1.zip", buffer_size=1)
    assert model.num_timesteps == 300 and model.seed == 1
    assert model.n_policy_samples == 100 and model.policy.su_net.reward_features_dim == 64  # the preset's values
    assert model.policy.posterior.counts.item() == 300  # every step's reward reached the BLR
    assert (run_dir / "evaluations.npz").is_file()

    monkeypatch.chdir(tmp_path)
    calls = []
    resample = SU.resample_weights

    def counting_resample(self, indices=None):
        calls.append(indices)
        resample(self, indices)

    monkeypatch.setattr(SU, "resample_weights", counting_resample)
    for mode in ("mean", "thompson"):
        calls.clear()
        capsys.readouterr()
        enjoy_main(["--algo", "su", "--env", "CartPole-v1", "-f", "logs", "--no-render", "-n", "120", "--action-mode", mode])
        played = capsys.readouterr().out
        assert f"SU action mode: {mode}" in played
        n_episodes = played.count("Episode Reward")
        assert n_episodes >= 1
        if mode == "mean":
            assert calls == []  # greedy on psi^T w: no draws
        else:
            assert len(calls) >= n_episodes  # a new draw at each episode start


def test_su_thompson_mode_acts_on_each_env_own_draw(tmp_path):
    from sb3_bdqn import SU
    from sb3_bdqn.zoo.enjoy import _InferenceLoader

    policy_kwargs = dict(net_arch=[32], phi_net_arch=[20], reward_features_dim=20, psi_init=None)
    kwargs = dict(buffer_size=100, policy_kwargs=policy_kwargs, seed=0)
    SU("MlpPolicy", "CartPole-v1", **kwargs).save(tmp_path / "model.zip")
    model = _InferenceLoader(SU, thompson_resample=True).load(tmp_path / "model.zip")
    assert model.replay_buffer.buffer_size == 1
    posterior = model.policy.posterior
    obs = np.zeros((3, 4), dtype=np.float32)
    model.predict(obs, episode_start=np.ones(3, dtype=bool))
    assert posterior.thompson_noise.shape[0] == 3  # trained with 1 env, played with 3: one draw per env
    before = posterior.thompson_noise.clone()
    model.predict(obs, episode_start=np.array([False, True, False]))
    assert (posterior.thompson_noise != before).any(dim=1).tolist() == [False, True, False]
    before = posterior.thompson_noise.clone()
    model.predict(obs, episode_start=np.ones(3, dtype=bool), deterministic=True)  # mean mode: no draw
    assert th.equal(posterior.thompson_noise, before)
    # env i acts on w + eps_i: give the draws opposite signs so that they disagree
    obs = np.random.default_rng(0).normal(size=(3, 4)).astype(np.float32)
    with th.no_grad():
        psi = model.policy.su_net.successor_features(th.as_tensor(obs))
        direction = th.randn(psi.shape[-1], generator=th.Generator().manual_seed(0))
        posterior.thompson_noise.copy_(th.stack([100 * direction, -100 * direction, 100 * direction]))
        weights = model.policy.su_net.reward_weights
        expected = [int((psi[i] @ (weights + posterior.thompson_noise[i])).argmax()) for i in range(3)]
    assert model.predict(obs, episode_start=np.zeros(3, dtype=bool))[0].tolist() == expected
    assert len(set(expected)) > 1  # the check above can tell draws apart


def test_sampler_gives_su_arguments():
    optuna = pytest.importorskip("optuna")
    import gymnasium as gym

    from sb3_bdqn import SU
    from sb3_bdqn.zoo.hyperparams_opt import (
        SU_NET_ARCHS,
        SU_PSI_INITS,
        SU_REWARD_FEATURE_NORMS,
        convert_su_params,
        sample_su_params,
    )

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    seen = set()
    for _ in range(8):
        trial = study.ask()
        arguments = sample_su_params(trial, 0, 1, {})
        assert convert_su_params(trial.params) == arguments  # --trial-id gives the same arguments
        model = SU("MlpPolicy", gym.make("CartPole-v1"), buffer_size=100, **arguments)
        raw = trial.params
        assert model.gamma == pytest.approx(1 - raw["one_minus_gamma"])
        assert model.batch_size == 2 ** raw["batch_size_pow"]
        assert model.train_freq.frequency == raw["train_freq"] and model.train_freq.unit.value == "step"
        assert model.gradient_steps == max(round(raw["train_freq"] * 2.0 ** raw["replay_ratio_pow"]), 1)
        net = model.policy.su_net
        assert net.net_arch == SU_NET_ARCHS[raw["net_arch"]] and net.reward_features_dim == raw["reward_features_dim"]
        assert net.psi_init == SU_PSI_INITS[raw["psi_init"]]
        assert net.normalize_reward_features == SU_REWARD_FEATURE_NORMS[raw["normalize_reward_features"]]
        assert net.shared_successor_features == raw["shared_successor_features"]
        assert model.resample_on_episode_end == (raw["resampling"] != "interval")
        assert model.sample_interval == (None if raw["resampling"] == "episode" else raw["sample_interval"])
        for name in (
            "prior_variance", "noise_variance", "n_policy_samples", "target_update_interval", "policy_noise_scale",
            "posterior_decay", "reward_loss", "detach_reward_features",
        ):  # fmt: skip
            assert getattr(model, name) == raw[name]
        seen.add(raw["resampling"])
        study.tell(trial, 0.0)
    assert len(seen) > 1


def test_optimize_su_and_trial_id(tmp_path, train_in_process):
    train = _in_process(train_in_process)
    storage = "optuna.log"
    output = train(
        "--algo", "su", "--env", "CartPole-v1", "-optimize", "--n-trials", "2", "-n", "400",
        "--n-startup-trials", "2", "--eval-episodes", "2", "--no-optim-plots", "--seed", "0",
        "--storage", storage, "--study-name", "su-test", "-params", "learning_starts:100",
        cwd=tmp_path,
    )  # fmt: skip
    assert "Number of finished trials:  2" in output
    output = train(
        "--algo", "su", "--env", "CartPole-v1", "-n", "200", "--eval-freq", "-1",
        "--storage", storage, "--study-name", "su-test", "--trial-id", "1", "-params", "learning_starts:50",
        cwd=tmp_path,
    )  # fmt: skip
    assert "Loading from Optuna study" in output
    assert list((tmp_path / "logs" / "su").glob("CartPole-v1_*/CartPole-v1.zip"))


def _su_sections() -> list[str]:
    from sb3_bdqn.zoo import hyperparams_file

    path = hyperparams_file("su")
    assert path is not None
    return list(yaml.safe_load(path.read_text()))


#: An env id for each su.yml section that is not itself an env id
SU_SECTION_ENVS = {"default": "MountainCar-v0", "atari": "PongNoFrameskip-v4"}


@pytest.mark.parametrize("section", _su_sections())
def test_su_preset_builds_a_model(tmp_path, section):
    """Every section of hyperparams/su.yml gives an SU model through the zoo's ExperimentManager (so presets cannot rot)."""
    import argparse

    import rl_zoo3.import_envs  # noqa: F401  (ALE ids)

    from sb3_bdqn import SU
    from sb3_bdqn.zoo import hyperparams_file, register_algos, register_envs
    from sb3_bdqn.zoo.train import _experiment_manager_class

    env_id = SU_SECTION_ENVS.get(section, section)
    register_algos(strict=True)
    register_envs(env_id)
    path = hyperparams_file("su")
    preset = yaml.safe_load(path.read_text())[section]
    manager = _experiment_manager_class()(
        argparse.Namespace(), "su", env_id, str(tmp_path), eval_freq=-1, verbose=0, config=str(path),
        hyperparams={"buffer_size": 200},  # a tiny replay instead of the preset's (1M for Atari)
    )  # fmt: skip
    model, _ = manager.setup_experiment()
    assert isinstance(model, SU)
    for name, value in preset.items():
        if name in ("gamma", "batch_size", "target_update_interval", "sample_interval", "resample_on_episode_end",
                    "prior_variance", "noise_variance", "covariance_scale", "n_policy_samples", "max_grad_norm",
                    "policy_noise_scale", "optimize_memory_usage", "learning_starts", "gradient_steps",
                    "posterior_decay", "reward_loss", "detach_reward_features"):  # fmt: skip
            assert getattr(model, name) == value, name
    if "learning_rate" in preset:
        assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(preset["learning_rate"])
    if "replay_buffer_class" in preset:
        assert type(model.replay_buffer).__name__ == preset["replay_buffer_class"].rsplit(".", 1)[-1]
    if section == "atari":
        assert model.observation_space.shape == (4, 84, 84)  # AtariWrapper + 4 stacked frames
    if "policy_kwargs" in preset:
        policy_kwargs = eval(preset["policy_kwargs"], {"th": th, "sb3_bdqn": __import__("sb3_bdqn")})
        net = model.policy.su_net
        for name in (
            "net_arch", "phi_net_arch", "reward_features_dim", "psi_init", "normalize_reward_features",
            "shared_successor_features"):  # fmt: skip
            if name in policy_kwargs:
                assert getattr(net, name) == policy_kwargs[name], name
    model.learn(8)  # acting, the posterior callback and (with learning_starts 0) training run


def test_su_deepsea_preset_is_the_deep_sea_recipe():
    """The DeepSea-v0 preset spells out the authors' tabular settings, SU_DEEP_SEA_KWARGS (tests/test_su_defaults.py)."""
    from sb3_bdqn.su import SU_DEEP_SEA_KWARGS
    from sb3_bdqn.zoo import hyperparams_file

    preset = dict(yaml.safe_load(hyperparams_file("su").read_text())["DeepSea-v0"])
    for name in ("n_timesteps", "policy", "monitor_kwargs"):
        preset.pop(name)
    preset["policy_kwargs"] = eval(preset.pop("policy_kwargs"))
    recipe = {name: list(value) if isinstance(value, tuple) else value for name, value in SU_DEEP_SEA_KWARGS.items()}
    assert preset == recipe
