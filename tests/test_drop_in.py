"""Drop-in parity with SB3's DQN: the q_net surface, BatchNorm handling, and arguments handled as DQN users expect."""

from copy import deepcopy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from sb3_bdqn import BDQN
from sb3_bdqn.bdqn.policies import BLRQNetwork

SMALL = dict(
    learning_starts=50,
    buffer_size=2_000,
    batch_size=16,
    target_update_interval=100,
    sample_interval=40,
    posterior_update_interval=150,
    posterior_batch_size=500,
    learning_rate=1e-3,
)


def test_q_net_maps_observations_to_q_values_with_the_trained_modules():
    model = BDQN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(net_arch=[16]), seed=0, **SMALL)
    model.learn(300)
    policy = model.policy
    assert model.q_net is policy.q_net and model.q_net_target is policy.q_net_target
    assert isinstance(model.q_net, BLRQNetwork)
    # the modules themselves, not copies
    assert model.q_net.feature_net is policy.feature_net and model.q_net_target.feature_net is policy.feature_net_target
    assert model.q_net.features_extractor is policy.feature_net.features_extractor
    assert model.q_net_target.features_extractor is policy.feature_net_target.features_extractor
    assert model.q_net.features_extractor is not model.q_net_target.features_extractor
    assert {id(p) for p in model.q_net.parameters()} == {id(p) for p in policy.feature_net.parameters()}
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(7)]))
    with th.no_grad():
        head = policy.blr_head
        assert th.allclose(model.q_net(obs), policy.feature_net(obs) @ head.posterior_mean.T)
        assert th.allclose(model.q_net_target(obs), policy.feature_net_target(obs) @ head.target_weights.T)
        np.testing.assert_array_equal(model.q_net._predict(obs).numpy(), model.predict(obs.numpy(), deterministic=True)[0])
    # one copy of every tensor in the saved state dict
    assert not any(key.startswith("q_net") for key in policy.state_dict())


def test_traced_q_net_gives_the_q_values_predict_acts_on():
    model = BDQN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(net_arch=[16]), seed=1, **SMALL)
    model.learn(300)
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(32)]))
    model.q_net.set_training_mode(False)
    traced = th.jit.trace(model.q_net, obs[:1])
    with th.no_grad():
        q_values = traced(obs)
    actions, _ = model.predict(obs.numpy(), deterministic=True)
    np.testing.assert_array_equal(q_values.argmax(dim=1).numpy(), actions)
    # the trace holds the weights of the moment: a new posterior changes predict, not the exported network
    assert th.allclose(q_values, model.q_net(obs).detach())


class FlattenBatchNormExtractor(BaseFeaturesExtractor):
    """A features extractor with BatchNorm (running statistics as buffers), as in SB3's train/eval tests."""

    def __init__(self, observation_space: spaces.Box) -> None:
        super().__init__(observation_space, int(np.prod(observation_space.shape)))
        self.flatten = nn.Flatten()
        self.batch_norm = nn.BatchNorm1d(self._features_dim)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.batch_norm(self.flatten(observations))


def test_batch_norm_statistics_update_only_in_training_mode_and_reach_the_target():
    copies: list[th.Tensor] = []

    class RecordingBDQN(BDQN):
        def _on_step(self) -> None:
            super()._on_step()
            if self._n_calls % self.target_update_interval == 0:
                copies.append(self.q_net.features_extractor.batch_norm.running_mean.clone())

    model = RecordingBDQN(
        "MlpPolicy",
        "CartPole-v1",
        policy_kwargs=dict(net_arch=[16], features_extractor_class=FlattenBatchNormExtractor),
        seed=0,
        **{**SMALL, "learning_starts": 0},
    )
    online = model.q_net.features_extractor.batch_norm
    target = model.q_net_target.features_extractor.batch_norm
    initial = online.running_mean.clone()
    model.learn(300)
    assert len(copies) == 3 and not th.allclose(copies[-1], initial)
    # the target holds the online statistics of its last update, not the initial ones
    assert th.equal(target.running_mean, copies[-1])
    # acting and evaluation (eval mode) leave them alone
    after_training = online.running_mean.clone()
    obs = np.stack([model.observation_space.sample() for _ in range(64)])
    model.predict(obs, deterministic=True)
    model.predict(obs, deterministic=False)
    assert th.equal(online.running_mean, after_training)
    # in training mode a forward pass updates them
    model.q_net.set_training_mode(True)
    model.q_net(th.as_tensor(obs))
    assert not th.allclose(online.running_mean, after_training)


def test_initial_draw_follows_covariance_scale():
    model = BDQN("MlpPolicy", "CartPole-v1", covariance_scale=0.0, seed=0)
    head = model.policy.blr_head
    assert th.equal(head.thompson_weights[0], head.posterior_mean)  # scale 0: greedy on the mean from step 0
    spread = {}
    for scale in (1.0, 1e-4):
        head = BDQN("MlpPolicy", "CartPole-v1", covariance_scale=scale, seed=0).policy.blr_head
        spread[scale] = (head.thompson_weights[0] - head.posterior_mean).std().item()
    # prior std is sqrt(0.001 * scale)
    assert spread[1.0] == pytest.approx(0.001**0.5, rel=0.2)
    assert spread[1e-4] == pytest.approx(1e-2 * spread[1.0], rel=1e-6)


def test_user_optimizer_kwargs_refine_the_papers_rmsprop():
    model = BDQN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(optimizer_kwargs=dict(weight_decay=1e-5)))
    optimizer = model.policy.optimizer
    assert isinstance(optimizer, th.optim.RMSprop)
    expected = dict(alpha=0.95, momentum=0.95, eps=0.01, centered=True, weight_decay=1e-5)
    assert {key: optimizer.defaults[key] for key in expected} == expected
    # a user value overrides the paper's
    model = BDQN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(optimizer_kwargs=dict(alpha=0.9)))
    assert model.policy.optimizer.defaults["alpha"] == 0.9 and model.policy.optimizer.defaults["momentum"] == 0.95
    # with their own optimizer class, the user's kwargs are all there is
    model = BDQN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(optimizer_class=th.optim.Adam))
    assert isinstance(model.policy.optimizer, th.optim.Adam) and model.policy.optimizer.defaults["eps"] == 1e-8


def test_callers_policy_kwargs_are_not_mutated():
    policy_kwargs = dict(net_arch=[16], optimizer_kwargs=dict(weight_decay=1e-5))
    original = deepcopy(policy_kwargs)
    BDQN("MlpPolicy", "CartPole-v1", policy_kwargs=policy_kwargs)
    assert policy_kwargs == original


def test_loading_another_optimizers_state_is_refused_clearly(tmp_path):
    adam = BDQN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(optimizer_class=th.optim.Adam), seed=0, **SMALL)
    adam.learn(100)
    adam.save(tmp_path / "adam.zip")
    rmsprop = BDQN("MlpPolicy", "CartPole-v1", seed=0, **SMALL)
    with pytest.raises(ValueError, match="optimizer_class"):
        rmsprop.set_parameters(str(tmp_path / "adam.zip"))
    # BDQN.load rebuilds the saved optimizer and resumes
    loaded = BDQN.load(tmp_path / "adam.zip", env=adam.get_env())
    assert isinstance(loaded.policy.optimizer, th.optim.Adam)
    loaded.learn(100, reset_num_timesteps=False)


def test_parameter_free_torso_is_a_fixed_feature_map():
    # net_arch=[] on FlattenExtractor: phi(x) = x, a Bayesian linear regression on the raw observation
    model = BDQN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(net_arch=[]), seed=0, **SMALL)
    assert list(model.policy.feature_net.parameters()) == []
    assert model.policy.blr_head.features_dim == 4
    before = model.policy.blr_head.posterior_mean.clone()
    model.learn(300)
    assert model.n_posterior_updates > 0 and not th.equal(model.policy.blr_head.posterior_mean, before)


class ConstantEnv(gym.Env):
    """Observation always 1, reward 1; episodes end after 3 steps by truncation or by termination."""

    observation_space = spaces.Box(0.0, 2.0, shape=(1,), dtype=np.float32)
    action_space = spaces.Discrete(2)

    def __init__(self, terminate: bool) -> None:
        self.terminate = terminate
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.ones(1, dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        end = self.t == 3
        return np.ones(1, dtype=np.float32), 1.0, end and self.terminate, end and not self.terminate, {}


@pytest.mark.parametrize("terminate", [False, True])
def test_posterior_bootstraps_through_truncation_not_termination(terminate):
    # phi(x) = x = 1: the posterior mean is the value itself. Truncation bootstraps every target
    # (fixed point W = 1 + gamma W = 2 at gamma 0.5); termination cuts one in three (W = 1 + gamma W * 2/3 = 1.5).
    model = BDQN(
        "MlpPolicy",
        ConstantEnv(terminate),
        policy_kwargs=dict(net_arch=[]),
        gamma=0.5,
        prior_variance=100.0,
        learning_starts=30,
        posterior_update_interval=30,
        posterior_batch_size=10_000,
        seed=0,
    )
    model.learn(900)  # 30 refreshes: the fixed-point iteration has converged
    expected = 1.5 if terminate else 2.0
    # min(B, replay) = 900 transitions drawn with replacement: the terminal share varies by a few percent
    np.testing.assert_allclose(model.policy.blr_head.posterior_mean.numpy().ravel(), expected, rtol=0.05)


@pytest.mark.parametrize("weights", ["q_net", "q_net_target"])
def test_q_net_save_and_load_alone(tmp_path, weights):
    # as SB3's test_save_load_q_net: the Q-network saved on its own loads into an equal network
    model = BDQN("MlpPolicy", "CartPole-v1", policy_kwargs=dict(net_arch=[16]), seed=0, **SMALL)
    model.learn(200)
    q_net = getattr(model, weights)
    obs = np.stack([model.observation_space.sample() for _ in range(10)])
    q_net.save(tmp_path / "q_net.pkl")
    loaded = BLRQNetwork.load(tmp_path / "q_net.pkl")
    assert loaded.feature_net is not q_net.feature_net
    for key, value in q_net.state_dict().items():
        assert th.equal(value, loaded.state_dict()[key])
    with th.no_grad():
        assert th.allclose(loaded(th.as_tensor(obs)), q_net(th.as_tensor(obs)))
    np.testing.assert_array_equal(loaded.predict(obs)[0], q_net.predict(obs)[0])
