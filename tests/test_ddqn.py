import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch.nn import functional as F

from sb3_bdqn import DDQN

TINY = dict(net_arch=[16])


def make_model(**kwargs) -> DDQN:
    kwargs.setdefault("learning_starts", 50)
    return DDQN(
        "MlpPolicy", "CartPole-v1", policy_kwargs=TINY, buffer_size=1_000, batch_size=16, seed=0, device="cpu", **kwargs
    )


def fixed_batch(batch_size: int, with_discounts: bool) -> ReplayBufferSamples:
    gen = th.Generator().manual_seed(0)
    return ReplayBufferSamples(
        observations=th.randn(batch_size, 4, generator=gen),
        actions=th.randint(0, 2, (batch_size, 1), generator=gen),
        next_observations=th.randn(batch_size, 4, generator=gen),
        dones=(th.arange(batch_size) % 3 == 0).float().reshape(-1, 1),
        rewards=th.randn(batch_size, 1, generator=gen),
        discounts=th.rand(batch_size, 1, generator=gen) if with_discounts else None,
    )


@pytest.mark.parametrize("with_discounts", [False, True])
def test_double_q_target(monkeypatch: pytest.MonkeyPatch, with_discounts: bool) -> None:
    model = make_model(gamma=0.9)
    model.learn(total_timesteps=1)  # sets up the logger
    # Make the target network differ from the online network, so that double-Q != max over the target net
    with th.no_grad():
        for param in model.q_net_target.parameters():
            param.add_(th.randn_like(param))

    batch = fixed_batch(64, with_discounts)
    with th.no_grad():
        online_next = model.q_net(batch.next_observations)
        target_next = model.q_net_target(batch.next_observations)
    greedy_online = online_next.argmax(dim=1, keepdim=True)
    assert (greedy_online != target_next.argmax(dim=1, keepdim=True)).any(), "test needs disagreeing networks"
    discounts: th.Tensor | float = batch.discounts if batch.discounts is not None else 0.9
    expected = batch.rewards + (1 - batch.dones) * discounts * target_next.gather(1, greedy_online)
    vanilla_dqn = batch.rewards + (1 - batch.dones) * discounts * target_next.max(dim=1, keepdim=True).values

    monkeypatch.setattr(model.replay_buffer, "sample", lambda *args, **kwargs: batch)
    recorded = []
    smooth_l1_loss = F.smooth_l1_loss

    def recording_loss(current, target):
        recorded.append((current.detach().clone(), target.detach().clone()))
        return smooth_l1_loss(current, target)

    monkeypatch.setattr(F, "smooth_l1_loss", recording_loss)
    with th.no_grad():
        expected_current = model.q_net(batch.observations).gather(1, batch.actions)
    model.train(gradient_steps=1, batch_size=64)

    assert len(recorded) == 1
    current, target = recorded[0]
    th.testing.assert_close(target, expected)
    th.testing.assert_close(current, expected_current)
    assert not th.allclose(target, vanilla_dqn)
    # Terminal transitions do not bootstrap
    th.testing.assert_close(target[batch.dones.bool()], batch.rewards[batch.dones.bool()])
    assert model._n_updates == 1


@pytest.mark.parametrize("n_steps", [1, 3])
def test_learn(n_steps: int) -> None:
    model = make_model(n_steps=n_steps, target_update_interval=100)
    assert isinstance(model, DQN)
    model.learn(total_timesteps=300)
    assert model.num_timesteps == 300
    assert model._n_updates > 0
    assert np.isfinite(model.logger.name_to_value["train/loss"])


def test_save_load(tmp_path) -> None:
    model = make_model()
    model.learn(total_timesteps=100)
    model.save(tmp_path / "ddqn")
    loaded = DDQN.load(tmp_path / "ddqn", device="cpu")
    assert type(loaded) is DDQN
    for param, loaded_param in zip(model.q_net.parameters(), loaded.q_net.parameters(), strict=True):
        th.testing.assert_close(param, loaded_param)
    obs = np.random.default_rng(0).normal(size=(10, 4)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    assert loaded.gamma == model.gamma and loaded.learning_starts == model.learning_starts
