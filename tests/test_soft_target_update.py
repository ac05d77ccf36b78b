"""The soft target update (``tau < 1``) of BDQN and SU: ``target <- (1 - tau) target + tau online``, every tensor."""

import pytest
import torch as th
from stable_baselines3.common.envs import FakeImageEnv

from sb3_bdqn import BDQN, SU


@pytest.mark.parametrize("algo", [BDQN, SU])
def test_soft_update_moves_every_target_tensor_by_tau(algo):
    env = FakeImageEnv(screen_height=36, screen_width=36, n_channels=1, discrete=True)
    policy_kwargs: dict = dict(features_extractor_kwargs=dict(features_dim=8))
    if algo is SU:
        # Every reward of this env is 0: from w = 0 (the default) w and phi get no gradient (w = 0 is then a fixed
        # point, and phi's gradient carries a factor w), so they stay equal to the target; from Xavier w all tensors train
        policy_kwargs["reward_weights_init"] = "xavier"
    kwargs = dict(policy_kwargs=policy_kwargs, buffer_size=100, learning_starts=20)
    model = algo("CnnPolicy", env, seed=0, tau=0.01, target_update_interval=10**6, **kwargs).learn(60)
    online = [p.detach().clone() for p in model.q_net.parameters()]
    target = [p.detach().clone() for p in model.q_net_target.parameters()]
    moved = [not th.equal(a, b) for a, b in zip(online, target, strict=True)]
    assert all(moved), moved  # training moved every online tensor away from the (never synced) target
    model.target_update_interval = 1
    model._on_step()
    for before, after, source in zip(target, model.q_net_target.parameters(), online, strict=True):
        # polyak_update computes target * (1 - tau) + tau * online in float32: a few ulps of the magnitudes
        expected = 0.99 * before + 0.01 * source
        bound = 4 * th.finfo(th.float32).eps * (0.99 * before.abs() + 0.01 * source.abs())
        assert ((after - expected).abs() <= bound).all()
