"""BDQN.train and the posterior refresh on fixed batches, against hand-computed losses and closed-form posteriors."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.envs import IdentityEnv
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import configure
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch.nn import functional as F

from sb3_bdqn import BDQN

SMALL = dict(
    learning_starts=50,
    buffer_size=2_000,
    batch_size=16,
    target_update_interval=100,
    sample_interval=40,
    posterior_update_interval=150,
    posterior_batch_size=500,
    learning_rate=1e-3,
    policy_kwargs=dict(net_arch=[16]),
)


def record_batch_rows(module: th.nn.Module, monkeypatch) -> list[int]:
    """The number of rows of every batch that ``module`` is called on from now on."""
    rows: list[int] = []
    forward = module.forward

    def spy(obs: th.Tensor) -> th.Tensor:
        rows.append(obs.shape[0])
        return forward(obs)

    monkeypatch.setattr(module, "forward", spy)
    return rows


def trained_model(**kwargs) -> BDQN:
    model = BDQN("MlpPolicy", "CartPole-v1", seed=0, **{**SMALL, **kwargs})
    model.learn(200)
    head = model.policy.blr_head
    with th.no_grad():  # make every weight set and torso differ, so that a wrong choice shows in the numbers
        head.thompson_weights.copy_(head.posterior_mean + th.randn_like(head.thompson_weights))
        for parameter in model.feature_net_target.parameters():
            parameter.add_(0.1 * th.randn_like(parameter))
    return model


def fixed_batch(model: BDQN, size: int, discounts: th.Tensor | None = None) -> ReplayBufferSamples:
    assert model.replay_buffer is not None
    batch = model.replay_buffer.sample(size)
    dones = th.zeros_like(batch.dones)
    dones[::3] = 1.0  # some terminal transitions
    return ReplayBufferSamples(batch.observations, batch.actions, batch.next_observations, dones, batch.rewards, discounts)


def use_batch(model: BDQN, batch: ReplayBufferSamples, monkeypatch: pytest.MonkeyPatch) -> list[int]:
    sizes: list[int] = []

    def sample(batch_size: int, env=None) -> ReplayBufferSamples:
        sizes.append(batch_size)
        return batch

    monkeypatch.setattr(model.replay_buffer, "sample", sample)
    return sizes


def hand_targets(model: BDQN, batch: ReplayBufferSamples, discount: th.Tensor | float) -> th.Tensor:
    """Eq. 9: a_hat from the online torso and the Thompson draw, its value from the target torso and W_target."""
    head = model.policy.blr_head
    with th.no_grad():
        a_hat = (model.feature_net(batch.next_observations) @ head.thompson_weights[0].T).argmax(dim=1, keepdim=True)
        next_q = (model.feature_net_target(batch.next_observations) @ head.posterior_mean.T).gather(1, a_hat)
    return batch.rewards + (1 - batch.dones) * discount * next_q


@pytest.mark.parametrize("loss_weights", ["sample", "mean"])
@pytest.mark.parametrize("loss", ["mse", "huber"])
@pytest.mark.parametrize("n_step_discounts", [False, True])
@pytest.mark.parametrize("joint_pass", [True, False])
def test_train_loss(loss_weights, loss, n_step_discounts, joint_pass, monkeypatch):
    model = trained_model(loss_weights=loss_weights, loss=loss)
    model.double_q_joint_pass = joint_pass  # one stacked pass over x and x', or two: the same loss
    # n-step replay hands per-transition discounts gamma^k (k < n where the episode ended early)
    discounts = th.tensor([[0.99**3], [0.99], [0.99**2], [0.99**3]]).repeat(8, 1) if n_step_discounts else None
    batch = fixed_batch(model, 32, discounts)
    use_batch(model, batch, monkeypatch)
    head = model.policy.blr_head
    weights = head.thompson_weights[0] if loss_weights == "sample" else head.posterior_mean
    with th.no_grad():
        prediction = (model.feature_net(batch.observations) @ weights.T).gather(1, batch.actions.long())
        target = hand_targets(model, batch, model.gamma if discounts is None else discounts)
    expected = F.mse_loss(prediction, target) if loss == "mse" else F.smooth_l1_loss(prediction, target)
    model.set_logger(configure(None, []))
    model.train(gradient_steps=1, batch_size=32)
    assert model.logger.name_to_value["train/loss"] == pytest.approx(expected.item(), rel=1e-5)
    # the other weight set or the other loss gives a different number: the check above can fail
    other = head.posterior_mean if loss_weights == "sample" else head.thompson_weights[0]
    with th.no_grad():
        other_prediction = (model.feature_net(batch.observations) @ other.T).gather(1, batch.actions.long())
    assert F.mse_loss(other_prediction, target).item() != pytest.approx(expected.item(), rel=1e-3)


def test_posterior_uses_n_step_discounts(monkeypatch):
    model = trained_model(prior_variance=0.5, noise_variance=0.3, posterior_batch_size=64)
    discounts = th.tensor([[0.5], [0.25]]).repeat(32, 1)
    batch = fixed_batch(model, 64, discounts)
    sizes = use_batch(model, batch, monkeypatch)
    targets = hand_targets(model, batch, discounts).double().numpy().ravel()
    with th.no_grad():
        features = model.feature_net(batch.observations).double().numpy()
    model.update_posterior()
    assert sizes == [64]
    actions = batch.actions.numpy().ravel()
    for action in range(2):
        phi, y = features[actions == action], targets[actions == action]
        precision = phi.T @ phi / 0.3 + np.eye(16) / 0.5
        mean = np.linalg.solve(precision, phi.T @ y / 0.3)
        np.testing.assert_allclose(model.policy.blr_head.posterior_mean[action].numpy(), mean, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("posterior_batch_size", [10_000, 80])
def test_posterior_batch_is_min_of_b_and_replay(posterior_batch_size):
    model = BDQN("MlpPolicy", "CartPole-v1", seed=0, **{**SMALL, "posterior_batch_size": posterior_batch_size})
    model.learn(120)
    assert model.replay_buffer is not None
    sizes: list[int] = []
    sample = model.replay_buffer.sample

    def counting_sample(batch_size: int, env=None) -> ReplayBufferSamples:
        sizes.append(batch_size)
        return sample(batch_size, env)

    model.replay_buffer.sample = counting_sample  # type: ignore[method-assign]
    model.update_posterior()
    assert (
        sum(sizes)
        == min(posterior_batch_size, model.replay_buffer.size())
        == model.logger.name_to_value["posterior/batch_size"]
    )


def test_refresh_streams_in_bounded_chunks(monkeypatch):
    # B = 5000 through the torso in chunks of 512: no pass sees more rows, whatever B
    model = BDQN(
        "MlpPolicy",
        "CartPole-v1",
        seed=0,
        **{**SMALL, "posterior_batch_size": 5_000, "buffer_size": 6_000, "learning_starts": 10**6},
    )
    model.learn(5_500)  # random warm-up actions only: fills the replay
    model.posterior_chunk_size = 512
    rows = record_batch_rows(model.feature_net, monkeypatch)
    model.update_posterior()
    assert max(rows) == 512 and sum(rows) == 2 * 5_000  # phi(x) and phi(x') of every sample (Eq. 9's a_hat)


def test_warmup_schedule():
    model = BDQN("MlpPolicy", "CartPole-v1")  # defaults: learning_starts 100, T_bayes 100k
    assert model.posterior_warmup_steps() == [100 * 2**k for k in range(10)]  # 100 ... 51200
    # learning starts at T_bayes or later: no warm-up refresh
    assert (
        BDQN("MlpPolicy", "CartPole-v1", learning_starts=1_000, posterior_update_interval=1_000).posterior_warmup_steps() == []
    )
    # learning_starts below the batch size: the first refresh waits for a batch
    assert BDQN("MlpPolicy", "CartPole-v1", learning_starts=0, posterior_update_interval=100).posterior_warmup_steps() == [
        32,
        64,
    ]


def test_default_bdqn_learns_what_default_dqn_learns():
    """Default arguments on a short run: the warm-up refreshes fit the posterior long before T_bayes = 100k."""
    scores = {}
    for name, algo in (("bdqn", BDQN), ("dqn", DQN)):
        model = algo("MlpPolicy", IdentityEnv(4), seed=0)
        model.learn(2_000)
        scores[name], _ = evaluate_policy(model, IdentityEnv(4), n_eval_episodes=10, warn=False)
        if name == "bdqn":
            assert model.n_posterior_updates == 5  # at 100, 200, 400, 800, 1600
    assert scores["dqn"] >= 70  # of 100: DQN with its defaults learns the task in 2000 steps
    assert scores["bdqn"] >= scores["dqn"]


@pytest.mark.parametrize(("joint_pass", "expected_rows"), [(None, [32, 32]), (False, [32, 32]), (True, [64])])
def test_double_q_pass_layout(joint_pass, expected_rows, monkeypatch):
    # None (default) on CPU: a gradient pass over x and a no-grad pass over x'; True: one stacked pass
    model = trained_model()
    model.double_q_joint_pass = joint_pass
    batch = fixed_batch(model, 32)
    rows = record_batch_rows(model.feature_net, monkeypatch)
    features, next_features = model._online_features(batch.observations, batch.next_observations)
    assert rows == expected_rows and features.requires_grad and next_features is not None
    assert not next_features.requires_grad
