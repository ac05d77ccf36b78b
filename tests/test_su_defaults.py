"""SU's constructor defaults for any Discrete task, and the authors' Deep Sea settings one argument set away."""

import copy
import inspect

import numpy as np
import pytest
import torch as th
import yaml
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import FakeImageEnv, IdentityEnv
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_bdqn import SU
from sb3_bdqn.envs import DeepSea
from sb3_bdqn.su import SU_DEEP_SEA_KWARGS
from sb3_bdqn.su import su as su_module
from sb3_bdqn.su.policies import SUPolicy
from sb3_bdqn.zoo import hyperparams_file

#: What an SU built from the DeepSea-v0 preset ran with when the constructor defaults were the Deep Sea settings: those
#: defaults (algorithm and SUPolicy), overridden by the preset of that time. The settings of the Deep Sea results.
DEEP_SEA_RESULTS_SETTINGS = dict(
    learning_rate=1e-3,
    buffer_size=1_000_000,
    learning_starts=0,
    batch_size=100,
    tau=1.0,
    gamma=1.0,
    train_freq=(1, "episode"),
    gradient_steps=40,
    replay_buffer_class=None,
    replay_buffer_kwargs=None,
    optimize_memory_usage=False,
    n_steps=1,
    target_update_interval=1,
    sample_interval=None,
    resample_on_episode_end=True,
    prior_variance=1.0,
    noise_variance=1.0,
    covariance_scale=1.0,
    n_policy_samples=20,
    policy_noise_scale=0.01,
    posterior_decay=0.0,
    policy_draws="independent",
    reward_loss="mse",
    detach_reward_features=True,
    max_grad_norm=None,
)
DEEP_SEA_RESULTS_POLICY = dict(
    net_arch=[],
    phi_net_arch=[20],
    reward_features_dim=20,
    psi_init=1.0,
    normalize_reward_features=False,
    reward_weights_init="zero",
    shared_successor_features=False,
    activation_fn=th.nn.ReLU,
)
#: Arguments that do not change what is learnt
NOT_SETTINGS = {"policy", "env", "stats_window_size", "tensorboard_log", "verbose", "seed", "device", "_init_setup_model"}


def deep_sea_preset() -> dict:
    """The DeepSea-v0 section of hyperparams/su.yml as constructor arguments."""
    preset = dict(yaml.safe_load(hyperparams_file("su").read_text())["DeepSea-v0"])
    for name in ("n_timesteps", "policy", "monitor_kwargs"):
        preset.pop(name)
    preset["policy_kwargs"] = eval(preset["policy_kwargs"], {"dict": dict})
    return {name: tuple(value) if isinstance(value, list) else value for name, value in preset.items()}


def resolved_settings(kwargs: dict) -> dict:
    """Every learning-relevant constructor argument of SU, the defaults overridden by ``kwargs``."""
    signature = inspect.signature(SU).parameters
    settings = {name: value.default for name, value in signature.items() if name not in NOT_SETTINGS | {"policy_kwargs"}}
    settings.update({name: value for name, value in kwargs.items() if name != "policy_kwargs"})
    return settings


def test_deep_sea_preset_resolves_to_the_settings_of_the_deep_sea_results():
    """Every argument SU takes, resolved from the DeepSea-v0 preset, equals the Deep Sea results' settings."""
    preset = deep_sea_preset()
    settings = resolved_settings(preset)
    assert settings.keys() == DEEP_SEA_RESULTS_SETTINGS.keys()  # a new argument must be added to both
    assert settings == DEEP_SEA_RESULTS_SETTINGS
    # the preset spells out every learning-relevant argument (so changing a default cannot change it)
    assert set(preset) >= set(DEEP_SEA_RESULTS_SETTINGS) - {
        "replay_buffer_class",
        "replay_buffer_kwargs",
        "optimize_memory_usage",
        "n_steps",
    }
    model = SU("MlpPolicy", DeepSea(size=10), **copy.deepcopy(preset))
    for name, value in DEEP_SEA_RESULTS_POLICY.items():
        assert getattr(model.su_net, name) == value, name
    assert type(model.policy) is SUPolicy and isinstance(model.policy.optimizer, th.optim.Adam)
    assert (model.su_net.psi_net.weight == 1).all() and (model.su_net.reward_weights == 0).all()
    assert all((layer.weight >= 0).all() for layer in model.su_net.phi_net if isinstance(layer, th.nn.Linear))


def test_deep_sea_recipe_equals_the_preset():
    """``SU_DEEP_SEA_KWARGS``, the documented recipe, holds the preset's values."""
    recipe = {name: tuple(value) if isinstance(value, list) else value for name, value in SU_DEEP_SEA_KWARGS.items()}
    assert recipe == deep_sea_preset()


def test_defaults_are_general():
    model = SU("MlpPolicy", "CartPole-v1")
    assert (model.gamma, model.learning_starts, model.batch_size, model.gradient_steps, model.max_grad_norm) == (
        0.99,
        100,
        32,
        1,
        10,
    )
    assert (model.train_freq.frequency, model.train_freq.unit.value) == (4, "step")
    assert model.target_update_interval == 1_000 and model.resample_on_episode_end and model.sample_interval is None
    su_net = model.su_net
    assert (su_net.net_arch, su_net.phi_net_arch, su_net.reward_features_dim) == ([64, 64], [], 64)
    assert su_net.psi_init is None and su_net.normalize_reward_features is True
    # the resolved policy arguments are saved with the model (a later change of defaults cannot change a saved model)
    assert model.policy_kwargs == dict(
        net_arch=[64, 64], phi_net_arch=[], reward_features_dim=64, psi_init=None, normalize_reward_features=True
    )
    # the user's arguments win; the CNN gets DQN's empty torso; a policy class of the user's gets nothing added
    assert SU("MlpPolicy", "CartPole-v1", policy_kwargs=dict(net_arch=[8])).su_net.net_arch == [8]
    cnn = SU("CnnPolicy", FakeImageEnv(screen_height=36, screen_width=36, discrete=True), buffer_size=100)
    assert cnn.su_net.net_arch == [] and cnn.su_net.reward_features_dim == 64

    class OwnPolicy(SUPolicy):
        pass

    assert SU(OwnPolicy, "CartPole-v1").policy_kwargs == {}


@pytest.mark.parametrize("n_envs", [1, 4])
def test_defaults_run_on_vec_envs_with_time_limits(n_envs, monkeypatch):
    """
    Default SU on CartPole cut at 20 steps: the cuts are stored as time-outs with the last observation as s', and
    the training targets bootstrap there (done 0 in the expected-SARSA targets, unlike the pole's falls, done 1).
    """
    limit = 20
    env = make_vec_env("CartPole-v1", n_envs=n_envs, seed=0, env_kwargs=dict(max_episode_steps=limit))
    model = SU("MlpPolicy", env, seed=0)
    cuts = []  # (buffer row, env, last observation) of every episode the time limit ended

    class RecordCuts(BaseCallback):
        def _on_step(self) -> bool:
            for index, info in enumerate(self.locals["infos"]):
                if info.get("TimeLimit.truncated", False):
                    cuts.append((self.model.replay_buffer.pos, index, info["terminal_observation"].copy()))
            return True

    batches, target_dones = [], []  # (s, s') of every batch the losses were computed on; the dones of its targets
    losses, targets = model.losses, su_module.expected_sarsa_targets

    def recording_losses(data):
        batches.append((data.observations.numpy(), data.next_observations.numpy()))
        return losses(data)

    def recording_targets(*args, **kwargs):
        target_dones.append(inspect.signature(targets).bind(*args, **kwargs).arguments["dones"].numpy().reshape(-1))
        return targets(*args, **kwargs)

    model.losses = recording_losses
    monkeypatch.setattr(su_module, "expected_sarsa_targets", recording_targets)
    model.learn(400, callback=RecordCuts())
    assert model.num_timesteps >= 400 and model._n_updates > 0
    assert model.policy.posterior.thompson_noise.shape == (n_envs, 64)
    buffer = model.replay_buffer
    rows = slice(0, buffer.pos)
    assert len(cuts) > 0 and buffer.timeouts[rows].sum() == len(cuts)
    for row, index, last_observation in cuts:
        assert buffer.timeouts[row, index] == 1 and buffer.dones[row, index] == 1
        assert np.array_equal(buffer.next_observations[row, index], last_observation)
    falls = (buffer.dones[rows] == 1) & (buffer.timeouts[rows] == 0)
    assert falls.sum() > 0
    # each trained transition found in the buffer (CartPole's float observations identify it): the done of its targets
    kinds = {(True, False): "fall", (True, True): "cut", (False, False): "step"}
    stored = {
        (buffer.observations[row, index].tobytes(), buffer.next_observations[row, index].tobytes()): kinds[
            bool(buffer.dones[row, index]), bool(buffer.timeouts[row, index])
        ]
        for row in range(buffer.pos)
        for index in range(n_envs)
    }
    dones_seen: dict[str, set[float]] = {"fall": set(), "cut": set(), "step": set()}
    for (observations, next_observations), dones in zip(batches, target_dones, strict=True):
        for obs, next_obs, done in zip(observations, next_observations, dones, strict=True):
            dones_seen[stored[obs.tobytes(), next_obs.tobytes()]].add(float(done))
    assert dones_seen == {"fall": {1.0}, "cut": {0.0}, "step": {0.0}}


def test_episode_train_freq_with_several_envs():
    """``(1, "episode")`` with several environments: a rollout (and its gradient steps) after every finished episode."""
    done_steps, rollout_ends = [], []

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            if self.locals["dones"].any():
                done_steps.append(self.n_calls)
            return True

        def _on_rollout_end(self) -> None:
            rollout_ends.append(self.n_calls)

    env = make_vec_env("CartPole-v1", n_envs=3, seed=0)
    model = SU("MlpPolicy", env, train_freq=(1, "episode"), gradient_steps=2, learning_starts=0, seed=0)
    model.learn(600, callback=Record())
    assert len(done_steps) > 10 and rollout_ends == done_steps
    assert model._n_updates == 2 * len(rollout_ends)


def test_default_su_learns_what_default_dqn_learns():
    """Default arguments on a short run of a time-limited task (as BDQN's test): SU at least as good as DQN."""
    scores = {}
    for name, algo in (("su", SU), ("dqn", DQN)):
        model = algo("MlpPolicy", IdentityEnv(4), seed=0)
        model.learn(2_000)
        scores[name], _ = evaluate_policy(model, IdentityEnv(4), n_eval_episodes=10, warn=False)
    assert scores["dqn"] >= 70  # of 100
    assert scores["su"] >= scores["dqn"]
