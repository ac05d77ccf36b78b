"""SU (and BDQN) guarantees that follow the authors' code: n-step refusal, the target network's w in the Q target,
posterior decay, warm-up observations, fresh draws at env resets, few host syncs, non-finite statistics refused."""

import contextlib
from collections.abc import Iterator

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.buffers import NStepReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.envs import IdentityEnv
from torch.nn import functional as F

from sb3_bdqn import BDQN, SU
from sb3_bdqn.common import blr

SMALL = dict(
    buffer_size=2_000,
    batch_size=16,
    train_freq=4,
    gradient_steps=1,
    n_policy_samples=8,
    policy_kwargs=dict(net_arch=[16], reward_features_dim=8),
)


def small_model(env="CartPole-v1", **kwargs) -> SU:
    return SU("MlpPolicy", env, **{**SMALL, **kwargs})


def test_n_step_replay_is_refused():
    """SU's successor-feature target needs phi at every step of an n-step return, which n-step replay does not keep."""
    with pytest.raises(ValueError, match="n_steps"):
        small_model(n_steps=3)
    with pytest.raises(ValueError, match="replay_buffer_class"):
        small_model(replay_buffer_class=NStepReplayBuffer, replay_buffer_kwargs=dict(n_steps=3, gamma=0.99))
    assert small_model(n_steps=1).n_steps == 1


def q_loss_by_hand(model: SU, data, weights: th.Tensor) -> th.Tensor:
    """SU's Q loss with pi_hat greedy on ``psi_tgt^T weights`` (policy_noise_scale 0: ties split evenly)."""
    with th.no_grad():
        rows = th.arange(data.actions.shape[0])
        psi = model.su_net.successor_features(data.observations)[rows, data.actions.long().reshape(-1)]
        next_psi = model.su_net_target.successor_features(data.next_observations)
        next_q = next_psi @ weights
        maxima = (next_q >= next_q.amax(dim=1, keepdim=True) - 1e-6 * (1 + next_q.amax(dim=1, keepdim=True).abs())).double()
        probabilities = (maxima / maxima.sum(dim=1, keepdim=True)).float()
        bootstrap = ((probabilities.unsqueeze(-1) * next_psi).sum(dim=1) @ weights).unsqueeze(-1)
        target = data.rewards + model.gamma * (1 - data.dones) * bootstrap
        return F.smooth_l1_loss((psi @ model.su_net.reward_weights).unsqueeze(-1), target)


def perturbed_model(**kwargs) -> tuple[SU, object]:
    """A trained model whose online w differs from the target w, and one replay minibatch."""
    model = small_model(seed=0, learning_starts=0, policy_noise_scale=0.0, target_update_interval=10**6, **kwargs)
    model.learn(200)
    with th.no_grad():
        model.su_net.reward_weights.add_(th.linspace(-1.0, 1.0, 8))
    assert not th.allclose(model.su_net.reward_weights, model.su_net_target.reward_weights)
    assert model.replay_buffer is not None
    return model, model.replay_buffer.sample(64)


def test_q_target_uses_the_target_networks_weights():
    """The w of the Q target and of pi_hat's means is the target network's (the Atari code's is the online one)."""
    model, data = perturbed_model()
    online, target = model.su_net.reward_weights.detach(), model.su_net_target.reward_weights.detach()
    with th.no_grad():
        q_loss = model.losses(data)[2]
    assert th.allclose(q_loss, q_loss_by_hand(model, data, target), rtol=1e-5)
    assert not th.allclose(q_loss, q_loss_by_hand(model, data, online), rtol=1e-3)


def test_posterior_decay_keeps_the_prior():
    """posterior_decay: the precision ``I / s_p^2 + sum (1 - delta)^age phi phi^T / s_n^2``, the prior undecayed."""
    decay = 0.01
    model = small_model(IdentityEnv(4, ep_length=7), posterior_decay=decay, learning_starts=10**6, seed=0)
    model.learn(60)
    posterior = model.policy.posterior
    posterior.refresh(model.prior_variance, model.noise_variance)
    chol = posterior.precision_cholesky[0]
    precision = chol @ chol.T
    expected = posterior.gram[0] / model.noise_variance + th.eye(8, dtype=th.float64) / model.prior_variance
    th.testing.assert_close(precision, expected, rtol=1e-9, atol=1e-12)
    assert float(posterior.counts) == 60  # the counts stay raw


def test_warmup_observations():
    """The phi of the uniformly random warm-up enter Sigma too (the Atari code leaves them out)."""
    model = small_model(IdentityEnv(4, ep_length=7), learning_starts=50, seed=0)
    model.learn(80)
    assert int(model.policy.posterior.counts) == 80


class RecordNoiseAtStart(BaseCallback):
    def _on_training_start(self) -> None:
        self.noise = self.model.policy.posterior.thompson_noise.clone()

    def _on_step(self) -> bool:
        return True


def test_fresh_draw_whenever_the_envs_are_reset(tmp_path):
    """
    learn(reset_num_timesteps=True) and a loaded model start new episodes: a fresh Thompson draw, not the rest of a
    half-used one; learn(reset_num_timesteps=False) continues the episode and its draw.
    """
    model = small_model(IdentityEnv(4, ep_length=100), learning_starts=0, seed=0)
    fresh = model.policy.posterior.thompson_noise.clone()
    record = RecordNoiseAtStart()
    model.learn(10, callback=record)
    assert th.equal(record.noise, fresh)  # a new model uses its first draw (seeded runs unchanged)
    used = model.policy.posterior.thompson_noise.clone()
    model.learn(10, callback=record, reset_num_timesteps=False)
    assert th.equal(record.noise, used)  # same episode, same draw
    used = model.policy.posterior.thompson_noise.clone()
    model.learn(10, callback=record, reset_num_timesteps=True)
    assert not th.equal(record.noise, used)
    model.save(tmp_path / "model.zip")
    saved = model.policy.posterior.thompson_noise.clone()
    loaded = SU.load(tmp_path / "model.zip", env=IdentityEnv(4, ep_length=100))
    assert th.equal(loaded.policy.posterior.thompson_noise, saved)
    loaded.learn(10, callback=record, reset_num_timesteps=False)  # a loaded model has no last observation: reset
    assert not th.equal(record.noise, saved)


@contextlib.contextmanager
def counted_syncs(monkeypatch: pytest.MonkeyPatch) -> Iterator[dict[str, int]]:
    """
    Counts the tensor methods that wait for the device (``item``, ``tolist``, ``cpu``, ``bool``) inside the block.

    :param monkeypatch: the test's monkeypatch, which restores the methods when the test ends
    :return: the counts per method name, final once the block is left
    """
    counts = dict.fromkeys(("item", "tolist", "cpu", "__bool__"), 0)
    active = True
    for name in counts:
        original = getattr(th.Tensor, name)

        def counted(tensor, *args, _name=name, _original=original, **kwargs):
            if active:
                counts[_name] += 1
            return _original(tensor, *args, **kwargs)

        monkeypatch.setattr(th.Tensor, name, counted)
    try:
        yield counts
    finally:
        active = False


def test_su_acting_and_training_make_no_per_step_syncs(monkeypatch):
    """
    Per environment step the actions come back to the host (one ``cpu()``) and the finiteness of the step's phi and
    reward, checked before they enter the BLR statistics (one ``bool``, after the actions' sync); the losses are read
    once per ``train`` call and the logs once per dump: over 400 steps of 100-step episodes with 8 training rounds, a
    few dozen other syncs.
    """
    model = small_model(IdentityEnv(4, ep_length=100), learning_starts=0, train_freq=50, gradient_steps=3, seed=0)
    with counted_syncs(monkeypatch) as counts:
        model.learn(400, log_interval=1)
    assert 400 <= counts["cpu"] <= 400 + 10, counts  # one per step: the actions
    assert 400 <= counts["__bool__"] <= 400 + 20, counts  # one per step: the finiteness check
    assert counts["item"] + counts["tolist"] <= 40, counts


def test_su_refuses_non_finite_statistics():
    """A non-finite reward (or phi) is refused before it enters the statistics; non-finite statistics at a refresh."""
    model = small_model(IdentityEnv(4, ep_length=100), learning_starts=0, seed=0)
    model.learn(10)
    posterior = model.policy.posterior
    before = {name: tensor.clone() for name, tensor in posterior.state_dict().items()}
    with pytest.raises(blr.NonFiniteStatisticsError, match="at step 12: the reward features"):
        model.observe_rewards(np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int64), np.array([np.nan]))
    for name, tensor in posterior.state_dict().items():
        assert th.equal(tensor, before[name]), name
    posterior.gram[0, 0, 0] = float("inf")
    with pytest.raises(blr.NonFiniteStatisticsError, match="not finite"):
        model.resample_weights()


def test_bdqn_train_reads_the_loss_once(monkeypatch):
    """BDQN's train keeps the per-step losses on the device and reads their mean once."""
    model = BDQN("MlpPolicy", "CartPole-v1", learning_starts=50, batch_size=16, policy_kwargs=dict(net_arch=[16]), seed=0)
    model.learn(100)
    with counted_syncs(monkeypatch) as counts:
        model.train(gradient_steps=20, batch_size=16)
    assert counts["item"] + counts["tolist"] <= 1, counts
    assert counts["__bool__"] <= 1, counts


def test_bdqn_acting_makes_no_per_step_syncs(monkeypatch):
    """
    BDQN's acting path: one ``cpu()`` per environment step (the actions), the Thompson/mean disagreement read once per
    log dump (4 dumps: 100-step episodes), not once per 4-step rollout; no training, no posterior refresh.
    """
    model = BDQN(
        "MlpPolicy",
        IdentityEnv(4, ep_length=100),
        learning_starts=0,
        train_freq=4,
        gradient_steps=0,
        batch_size=16,
        policy_kwargs=dict(net_arch=[16]),
        seed=0,
    )
    model.update_posterior = lambda: None  # type: ignore[method-assign]
    with counted_syncs(monkeypatch) as counts:
        model.learn(400, log_interval=1)
    assert 400 <= counts["cpu"] <= 400 + 10, counts  # one per step: the actions
    assert counts["item"] + counts["tolist"] + counts["__bool__"] <= 10, counts
