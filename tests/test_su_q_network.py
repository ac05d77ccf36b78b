"""SU's ``q_net`` as SB3's QNetwork (rebuilt from its constructor parameters), its state-dict dtypes, w's initialisation."""

import copy
import math

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.envs import FakeImageEnv, IdentityEnv

from sb3_bdqn import SU
from sb3_bdqn.envs import DeepSea
from sb3_bdqn.su import SU_DEEP_SEA_KWARGS
from sb3_bdqn.su.policies import SUNetwork, SUQNetwork

SMALL = dict(buffer_size=500, batch_size=16, learning_starts=20, train_freq=4, gradient_steps=1)


@pytest.mark.parametrize("policy", ["MlpPolicy", "CnnPolicy"])
def test_q_net_save_load_round_trip(tmp_path, policy):
    if policy == "MlpPolicy":
        env, kwargs = IdentityEnv(4), dict(policy_kwargs=dict(net_arch=[16], reward_features_dim=8))
    else:
        env = FakeImageEnv(screen_height=36, screen_width=36, n_channels=1, discrete=True)
        kwargs = dict(policy_kwargs=dict(features_extractor_kwargs=dict(features_dim=16), reward_features_dim=8))
    model = SU(policy, env, seed=0, **SMALL, **kwargs).learn(60)
    obs = np.stack([env.observation_space.sample() for _ in range(8)])
    q_net = model.q_net
    assert isinstance(q_net, SUQNetwork) and q_net.su_net is model.policy.su_net  # the policy's own network
    with th.no_grad():
        expected = q_net(q_net.obs_to_tensor(obs)[0])
    q_net.save(tmp_path / "q_net.pkl")
    loaded = SUQNetwork.load(tmp_path / "q_net.pkl")
    assert loaded.su_net is not model.policy.su_net
    assert loaded.state_dict().keys() == q_net.state_dict().keys()
    for key, value in q_net.state_dict().items():
        assert th.equal(loaded.state_dict()[key], value), key
    with th.no_grad():
        assert th.equal(loaded(loaded.obs_to_tensor(obs)[0]), expected)
    # built from the constructor parameters alone, like SB3's QNetwork
    rebuilt = SUQNetwork(**q_net._get_constructor_parameters())
    assert rebuilt.su_net is not q_net.su_net and isinstance(rebuilt.su_net, SUNetwork)


def test_state_dict_holds_floating_point_tensors_only(tmp_path):
    model = SU("MlpPolicy", IdentityEnv(4), seed=0, **SMALL).learn(40)
    state = model.policy.state_dict()
    assert all(value.is_floating_point() for value in state.values()), {k: v.dtype for k, v in state.items()}
    posterior = model.policy.posterior
    assert posterior.counts.dtype == th.float64 and int(posterior.counts.item()) == 40
    # code that treats a state dict as float tensors (random values, as SB3's save/load tests write) works
    model.policy.load_state_dict({name: th.rand_like(value) for name, value in state.items()})
    # an old Long count (models saved before the counts were float64) loads into the float64 buffer
    state = model.policy.state_dict()
    state["posterior.counts"] = th.tensor([123], dtype=th.long)
    model.policy.load_state_dict(state)
    assert posterior.counts.dtype == th.float64 and posterior.counts.item() == 123.0


def test_reward_weights_init():
    d = 20
    kwargs = dict(policy_kwargs=dict(reward_features_dim=d))
    zero = SU("MlpPolicy", IdentityEnv(4), seed=0, **kwargs)
    assert th.equal(zero.policy.su_net.reward_weights.detach(), th.zeros(d))
    kwargs["policy_kwargs"]["reward_weights_init"] = "xavier"
    xavier = SU("MlpPolicy", IdentityEnv(4), seed=0, **kwargs)
    weights = xavier.policy.su_net.reward_weights.detach()
    # Xavier-uniform for a Linear(d, 1) weight: U(-a, a), a = sqrt(6 / (d + 1)); std a / sqrt(3)
    bound = math.sqrt(6 / (d + 1))
    assert (weights.abs() <= bound).all() and (weights != 0).all()
    assert 0.5 * bound / math.sqrt(3) < float(weights.std()) < 1.5 * bound / math.sqrt(3)
    # the target starts equal, and the option survives save/load of the policy
    assert th.equal(xavier.policy.su_net_target.reward_weights.detach(), weights)
    assert xavier.policy._get_constructor_parameters()["reward_weights_init"] == "xavier"
    with pytest.raises(ValueError, match="reward_weights_init must be 'zero' or 'xavier'"):
        SU("MlpPolicy", IdentityEnv(4), policy_kwargs=dict(reward_weights_init="normal"))


def test_reward_features_bias_option(tmp_path):
    """Without biases, training on one one-hot state leaves the first layer's features of another state untouched."""
    env = DeepSea(size=4)
    kwargs = copy.deepcopy(SU_DEEP_SEA_KWARGS)
    with_bias = SU("MlpPolicy", env, seed=0, **kwargs)
    assert [name for name, _ in with_bias.policy.su_net.phi_net.named_parameters()] == [
        "0.weight",
        "0.bias",
        "2.weight",
        "2.bias",
    ]
    kwargs["policy_kwargs"]["reward_features_bias"] = False
    model = SU("MlpPolicy", env, seed=0, **kwargs)
    assert [name for name, _ in model.policy.su_net.phi_net.named_parameters()] == ["0.weight", "2.weight"]
    states = th.eye(16).reshape(16, 4, 4)
    for network, changes_other_state in ((with_bias.policy.su_net, True), (model.policy.su_net, False)):
        first_layer = network.phi_net[:2]
        before = first_layer(states[5].reshape(1, -1)).detach().clone()
        optimizer = th.optim.SGD(network.parameters(), lr=0.1)
        for _ in range(5):
            phi, _ = network.features(states[:1])
            optimizer.zero_grad()
            ((phi[:, 0] @ th.ones(20)) - 1.0).square().mean().backward()
            optimizer.step()
        after = first_layer(states[5].reshape(1, -1)).detach()
        assert (not th.equal(before, after)) == changes_other_state
    model.save(tmp_path / "model.zip")
    loaded = SU.load(tmp_path / "model.zip")
    assert loaded.policy.su_net.reward_features_bias is False
    assert loaded.policy._get_constructor_parameters()["reward_features_bias"] is False
    with pytest.raises(ValueError, match="reward_features_bias must be True or False"):
        SU("MlpPolicy", IdentityEnv(4), policy_kwargs=dict(reward_features_bias=1))
