"""Successor Uncertainties (issue 8): posterior, expected-SARSA targets, schedules, save/load, VecEnv, learning."""

import math
from copy import deepcopy
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from precision import U64, float32_mlp_error, float32_normalize_error, gamma, posterior_error
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import FakeImageEnv, IdentityEnv, SimpleMultiObsEnv
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv
from torch import nn
from torch.nn import functional as F

from sb3_bdqn import SU
from sb3_bdqn.common import blr
from sb3_bdqn.envs import DeepSea
from sb3_bdqn.su import SU_DEEP_SEA_KWARGS
from sb3_bdqn.su.policies import CnnPolicy, MlpPolicy, MultiInputPolicy, SUPolicy, SUQNetwork, random_argmax
from sb3_bdqn.su.su import expected_sarsa_targets, thompson_probabilities

# With the tabular code's learning_starts, gamma, target period, clipping and heads (the defaults for Deep Sea's
# one-hot states), on a smaller scale
SMALL = dict(
    buffer_size=2_000,
    batch_size=16,
    train_freq=4,
    gradient_steps=1,
    n_policy_samples=8,
    learning_starts=0,
    gamma=1.0,
    target_update_interval=1,
    max_grad_norm=None,
    policy_kwargs=dict(net_arch=[16], phi_net_arch=[8], reward_features_dim=8, psi_init=1.0, normalize_reward_features=False),
)


def small_model(env="CartPole-v1", **kwargs) -> SU:
    return SU("MlpPolicy", env, **{**SMALL, **kwargs})


def record_blr_inputs(monkeypatch: pytest.MonkeyPatch) -> list[tuple[th.Tensor, th.Tensor]]:
    """Every ``(features, targets)`` chunk fed to a BLR's statistics from now on, as given (a list filled as it runs)."""
    seen: list[tuple[th.Tensor, th.Tensor]] = []
    update = blr.BLRStatistics.update

    def recording_update(self: blr.BLRStatistics, features: th.Tensor, *args: Any, **kwargs: Any) -> None:
        targets = kwargs["targets"] if "targets" in kwargs else args[1]
        seen.append((features.detach().clone(), targets.detach().reshape(-1).clone()))
        update(self, features, *args, **kwargs)

    monkeypatch.setattr(blr.BLRStatistics, "update", recording_update)
    return seen


def taken_reward_features(model: SU, observations: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    phi(s, a) of the taken actions in float64, and a bound on the rounding error of the model's float32 phi
    (:func:`precision.float32_mlp_error`: torso and phi head, then the normalisation).

    :param observations: Discrete observations, shape (n,): their one-hot encoding is exact
    :param actions: Actions taken, shape (n,)
    """
    net = model.su_net
    obs, _ = model.policy.obs_to_tensor(observations.reshape(-1))
    hidden = net.extract_features(obs, net.features_extractor)
    assert set(hidden.unique().tolist()) <= {0.0, 1.0}
    layers = [*net.torso, *net.phi_net] if isinstance(net.torso, nn.Sequential) else [net.torso, *net.phi_net]
    values, errors = float32_mlp_error(layers, hidden)
    if net.normalize_reward_features == "joint":
        values, errors = float32_normalize_error(values, errors)
    shape = (-1, net.n_actions, net.reward_features_dim)
    values, errors = values.reshape(shape), errors.reshape(shape)
    if net.normalize_reward_features is True:
        values, errors = float32_normalize_error(values, errors)
    rows, taken = np.arange(len(actions)), actions.astype(np.int64)
    return values[rows, taken], errors[rows, taken]


def test_public_api_and_paper_defaults():
    assert SU.policy_aliases == {"MlpPolicy": MlpPolicy, "CnnPolicy": CnnPolicy, "MultiInputPolicy": MultiInputPolicy}
    model = SU("MlpPolicy", DeepSea(size=5), **deepcopy(SU_DEEP_SEA_KWARGS))
    # the authors' tabular Deep Sea settings, except the replay: SB3 DQN's 1e6, every transition in a Deep Sea budget
    assert (model.prior_variance, model.noise_variance, model.gamma, model.policy_noise_scale) == (1.0, 1.0, 1.0, 0.01)
    assert (model.batch_size, model.buffer_size, model.learning_rate, model.gradient_steps) == (100, 1_000_000, 1e-3, 40)
    assert (model.train_freq.frequency, model.train_freq.unit.value) == (1, "episode")
    assert model.n_policy_samples == 20 and model.resample_on_episode_end and model.sample_interval is None
    assert model.reward_loss == "mse" and model.detach_reward_features  # the tabular code's losses
    policy = model.policy
    assert policy.su_net.reward_features_dim == 20 and policy.posterior.thompson_noise.shape == (1, 20)
    assert isinstance(policy.optimizer, th.optim.Adam) and policy.optimizer.defaults["fused"]
    # one optimizer over the online network, w included; the posterior holds buffers only
    assert {id(p) for group in policy.optimizer.param_groups for p in group["params"]} == {
        id(p) for p in policy.su_net.parameters()
    }
    assert any(p is policy.su_net.reward_weights for p in policy.su_net.parameters())
    assert list(policy.posterior.parameters()) == []
    buffers = {name for name, _ in policy.named_buffers()}
    assert {
        f"posterior.{name}" for name in ("gram", "feature_target", "counts", "precision_cholesky", "thompson_noise")
    } <= buffers
    assert policy.posterior.precision_cholesky.dtype == th.float64 and policy.posterior.gram.dtype == th.float64
    # the authors' initialisation: non-negative phi weights, psi weights 1, w 0
    assert all((layer.weight >= 0).all() for layer in policy.su_net.phi_net if isinstance(layer, th.nn.Linear))
    assert (policy.su_net.psi_net.weight == 1).all() and (policy.su_net.reward_weights == 0).all()


@pytest.mark.parametrize(
    "optimizer_class, optimizer_kwargs, fused",
    [
        (th.optim.Adam, dict(eps=1e-5), True),  # the user's arguments kept, fused added
        (th.optim.AdamW, None, True),
        (th.optim.Adam, dict(foreach=True), None),  # the user chose an implementation
        (th.optim.Adam, dict(fused=False), False),
        (th.optim.RMSprop, None, "absent"),  # no fused kernel asked of other optimizers
    ],
)
def test_fused_adam_unless_the_user_chooses(optimizer_class, optimizer_kwargs, fused):
    model = small_model(policy_kwargs=dict(net_arch=[16], optimizer_class=optimizer_class, optimizer_kwargs=optimizer_kwargs))
    defaults = model.policy.optimizer.defaults
    assert defaults.get("fused", "absent") == fused
    if optimizer_kwargs:
        assert all(defaults[name] == value for name, value in optimizer_kwargs.items())
        assert model.policy.optimizer_kwargs == optimizer_kwargs  # saved as given: the choice is made again on load
    model.learn(40)
    assert model._n_updates > 0  # the optimizer stepped on this device


def test_q_net_surface():
    model = small_model(seed=0)
    model.learn(200)
    policy = model.policy
    assert isinstance(model.q_net, SUQNetwork) and model.q_net.su_net is policy.su_net
    assert model.q_net_target.su_net is policy.su_net_target
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(7)]))
    with th.no_grad():
        psi = policy.su_net.successor_features(obs)
        assert th.allclose(model.q_net(obs), psi @ policy.su_net.reward_weights)
        target_psi = policy.su_net_target.successor_features(obs)
        assert th.allclose(model.q_net_target(obs), target_psi @ policy.su_net_target.reward_weights)
    np.testing.assert_array_equal(model.q_net._predict(obs).numpy(), model.predict(obs.numpy(), deterministic=True)[0])
    assert not any(key.startswith("q_net") for key in policy.state_dict())


@pytest.mark.parametrize("mode", [True, "joint"])
def test_normalized_reward_features(tmp_path, mode):
    """
    normalize_reward_features: unit-norm phi(s, a) (True) or phi(s, .) over the actions ("joint") wherever phi is used
    (BLR, losses), kept through save/load.
    """
    kwargs = {**SMALL["policy_kwargs"], "normalize_reward_features": mode}
    model = small_model(seed=0, learning_starts=0, policy_kwargs=kwargs)
    observed: list[th.Tensor] = []

    class RecordPhi(BaseCallback):
        def _on_step(self) -> bool:
            observed.append(self.model._acting_reward_features.clone())
            return True

    model.learn(120, callback=RecordPhi())
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(7)]))
    with th.no_grad():
        phi, _ = model.su_net.features(obs)
        raw = model.su_net.phi_net(model.su_net.torso(model.su_net.extract_features(obs, model.su_net.features_extractor)))
    per_action, joint = phi.norm(dim=-1), phi.flatten(1).norm(dim=-1)
    normalised, other = (per_action, joint) if mode is True else (joint, per_action)
    assert th.allclose(normalised[normalised > 0], th.ones(()), atol=1e-6)
    assert not th.allclose(other, th.ones(()), atol=1e-3)
    assert not th.allclose(raw.view_as(phi).norm(dim=-1), per_action)
    # The BLR saw these features: the trace of sum phi phi^T is the sum of their squared norms (per action: 1 each)
    posterior = model.policy.posterior
    squared_norms = float(sum((phi_a.double() ** 2).sum() for phi_a in observed))
    assert math.isclose(float(posterior.gram[0].trace()), squared_norms, rel_tol=1e-9)
    if mode is True:
        assert math.isclose(squared_norms, int(posterior.counts[0]), rel_tol=1e-6)
    model.save(tmp_path / "model.zip")
    loaded = SU.load(tmp_path / "model.zip")
    assert loaded.su_net.normalize_reward_features == mode == loaded.su_net_target.normalize_reward_features
    with th.no_grad():
        assert th.equal(loaded.su_net.features(obs)[0], phi)


def test_shared_successor_features(tmp_path):
    """shared_successor_features: psi(s, a) = ReLU(u_a) + ReLU(u_shared) from one (|A| + 1) d layer, kept through save/load."""
    kwargs = {**SMALL["policy_kwargs"], "shared_successor_features": True}
    model = small_model(seed=0, learning_starts=0, policy_kwargs=kwargs)
    model.learn(120)
    su_net, d = model.su_net, 8
    assert su_net.psi_net.out_features == 3 * d and su_net.psi_net.bias is not None
    obs = th.as_tensor(np.stack([model.observation_space.sample() for _ in range(7)]))
    with th.no_grad():
        _, psi = su_net.features(obs)
        parts = th.relu(su_net.psi_net(su_net.torso(su_net.extract_features(obs, su_net.features_extractor))))
    for action in range(2):
        assert th.allclose(psi[:, action], parts[:, action * d : (action + 1) * d] + parts[:, 2 * d :])
    assert th.equal(su_net.successor_features(obs), psi) and th.equal(su_net(obs), psi @ su_net.reward_weights)
    # the default head is untouched: one bias-free linear map per action
    default_head = small_model().su_net.psi_net
    assert default_head.out_features == 2 * d and default_head.bias is None
    model.save(tmp_path / "model.zip")
    loaded = SU.load(tmp_path / "model.zip")
    assert loaded.su_net.shared_successor_features and loaded.su_net_target.shared_successor_features
    with th.no_grad():
        assert th.equal(loaded.su_net.successor_features(obs), psi)


@pytest.mark.parametrize("thompson_acting", [False, True])
def test_posterior_matches_numpy_closed_form(thompson_acting, monkeypatch):
    """
    Sigma^-1 = I / s_p^2 + Phi^T Phi / s_n^2 and mu = Sigma Phi^T r / s_n^2 over every step, phi(s, a) of the taken a:
    from a pass of its own after uniformly random actions (warm-up), from the acting pass after Thompson actions.
    """
    seen = record_blr_inputs(monkeypatch)
    # no gradient step, so phi at acting time equals phi now
    no_training = dict(learning_starts=0, gradient_steps=0) if thompson_acting else dict(learning_starts=10**6)
    model = small_model(IdentityEnv(4, ep_length=7), prior_variance=0.7, noise_variance=2.5, seed=0, **no_training)
    model.learn(60)
    buffer, posterior = model.replay_buffer, model.policy.posterior
    assert buffer is not None and int(posterior.counts) == 60
    observed, targets = (th.cat(parts).double().numpy() for parts in zip(*seen, strict=True))
    rewards = buffer.rewards[:60, 0].astype(np.float64)
    assert np.array_equal(targets, rewards) and 0 < rewards.sum() < 60  # both reward values occur
    # What the BLR observed is phi(s, a) of the taken actions, computed in float32 (one step at a time when acting):
    # within the float32 rounding bound of the float64 phi (tests/precision.py)
    features, feature_errors = taken_reward_features(model, buffer.observations[:60, 0], buffer.actions[:60, 0, 0])
    assert (np.abs(observed - features) <= feature_errors).all()
    # The posterior of those observations: float64 algebra, within the bounds of its rounding (any CPU, any kernel)
    precision, mean, precision_error, mean_error = posterior_error(observed, np.zeros_like(observed), rewards, 0.7, 2.5)
    covariance = np.linalg.inv(precision)
    blr_mean = posterior.refresh(0.7, 2.5).numpy()
    chol = posterior.precision_cholesky[0].numpy()
    assert (np.abs(chol @ chol.T - precision) <= precision_error).all()
    assert (np.abs(blr_mean - mean) <= mean_error).all()
    # the bounds are far below what a wrong posterior moves: a noise variance 1% off
    assert (np.abs(posterior_error(observed, np.zeros_like(observed), rewards, 0.7, 2.525)[1] - mean) > 1e6 * mean_error).any()
    # draws of eps have covariance Sigma (5 sigma of the Monte-Carlo error on each entry)
    draws = posterior.draw_noise(40_000, covariance_scale=1.0).numpy()
    np.testing.assert_allclose(np.cov(draws.T), covariance, atol=5 * np.sqrt(2 / 40_000) * np.abs(covariance).max())
    np.testing.assert_allclose(
        posterior.draw_noise(40_000, covariance_scale=0.25).numpy().std(axis=0), 0.5 * np.sqrt(np.diag(covariance)), rtol=0.03
    )


def test_thompson_probabilities_hand_computed():
    q_values = th.tensor([[1.0, 2.0, 0.0], [3.0, 3.0, -1.0]])
    # no spread: the greedy action, exact ties split evenly (the expectation of a random tie-break), even with one draw
    greedy = thompson_probabilities(q_values, th.zeros(2, 3), n_samples=1)
    assert th.equal(greedy, th.tensor([[0.0, 1.0, 0.0], [0.5, 0.5, 0.0]]))
    # ties within the relative tolerance of random_argmax count as ties, larger gaps do not
    near = thompson_probabilities(th.tensor([[1.0, 1.0 + 1e-7, 1.0 - 1e-3]]), th.zeros(1, 3), n_samples=1)
    assert th.equal(near, th.tensor([[0.5, 0.5, 0.0]]))
    # independent normals: P(N(0, 1) > N(0.5, 1)) = Phi(-0.5 / sqrt(2)) = 0.3618
    spread = thompson_probabilities(th.tensor([[0.0, 0.5]]), th.ones(1, 2), n_samples=40_000)
    expected = 0.5 * (1 + math.erf(-0.5 / math.sqrt(2) / math.sqrt(2)))
    assert abs(float(spread[0, 0]) - expected) < 0.01 and th.allclose(spread.sum(dim=1), th.ones(1))
    assert set(random_argmax(th.tensor([[1.0, 3.0, 3.0]]).expand(200, 3)).tolist()) == {1, 2}


def test_posterior_decay_weights_observations_by_age(monkeypatch):
    """posterior_decay: Sigma^-1 = I / s_p^2 + sum_i (1 - decay)^(age_i) phi_i phi_i^T / s_n^2, age 0 for the last step."""
    seen = record_blr_inputs(monkeypatch)
    model = small_model(IdentityEnv(4, ep_length=7), learning_starts=10**6, posterior_decay=0.05, seed=0)
    model.learn(60)
    buffer, posterior = model.replay_buffer, model.policy.posterior
    assert buffer is not None
    observed, rewards = (th.cat(parts).double().numpy() for parts in zip(*seen, strict=True))
    features, errors = taken_reward_features(model, buffer.observations[:60, 0], buffer.actions[:60, 0, 0])
    assert (np.abs(observed - features) <= errors).all()
    weights = 0.95 ** np.arange(59, -1, -1)
    weighted = observed * weights[:, None]
    # float64 rounding on both sides: n = 60 terms summed, each scaled by 0.95 up to 59 times (tests/precision.py)
    accumulation = 2 * gamma(2 * 60 + 2, U64)
    gram_error = accumulation * np.abs(weighted).T @ np.abs(observed)
    target_error = accumulation * np.abs(weighted).T @ np.abs(rewards)
    assert (np.abs(posterior.gram[0].numpy() - weighted.T @ observed) <= gram_error).all()
    assert (np.abs(posterior.feature_target[0].numpy() - weighted.T @ rewards) <= target_error).all()
    # the bounds are far below the effect of one decay step more or less
    assert (np.abs(0.95 * weighted.T @ observed - weighted.T @ observed) > 1e6 * gram_error).any()
    assert int(posterior.counts) == 60


def test_q_std_matches_numpy():
    """``sqrt(psi^T Sigma psi)`` per (s, a) from the factor of ``Sigma^-1``."""
    model = small_model(IdentityEnv(4, ep_length=7), learning_starts=10**6, seed=0)
    model.learn(60)
    posterior = model.policy.posterior
    posterior.refresh(model.prior_variance, model.noise_variance)
    psi = th.randn(5, 4, 8)
    chol = posterior.precision_cholesky[0].numpy()
    covariance = np.linalg.inv(chol @ chol.T)
    expected = np.sqrt(np.einsum("nad,de,nae->na", psi.double().numpy(), covariance, psi.double().numpy()))
    np.testing.assert_allclose(posterior.q_std(psi).numpy(), expected, rtol=1e-10)


def test_expected_sarsa_targets_hand_computed():
    phi = th.tensor([[1.0, 2.0], [0.5, 0.0]])
    rewards = th.tensor([[1.0], [-1.0]])
    next_psi = th.tensor([[[1.0, 0.0], [3.0, 4.0]], [[2.0, 2.0], [0.0, 6.0]]])
    probabilities = th.tensor([[0.25, 0.75], [1.0, 0.0]])
    weights = th.tensor([0.5, -1.0])
    dones = th.tensor([[0.0], [1.0]])
    successor, q = expected_sarsa_targets(phi, rewards, next_psi, probabilities, weights, dones, gamma=0.9)
    # row 0: psi_bar = 0.25 (1, 0) + 0.75 (3, 4) = (2.5, 3); target phi + 0.9 psi_bar = (3.25, 4.7);
    #        Q: 1 + 0.9 * (2.5 * 0.5 - 3) = -0.575. Row 1 is terminal: phi and r.
    assert th.allclose(successor, th.tensor([[3.25, 4.7], [0.5, 0.0]]))
    assert th.allclose(q, th.tensor([[-0.575], [-1.0]]))
    # the greedy action at s' of row 0 under w is 0 (0.5 > -2.5): the Thompson-weighted target differs from it
    greedy_successor, _ = expected_sarsa_targets(
        phi, rewards, next_psi, th.tensor([[1.0, 0.0], [1.0, 0.0]]), weights, dones, 0.9
    )
    assert not th.allclose(greedy_successor, successor)


def test_train_uses_the_thompson_policy_at_the_next_state(monkeypatch):
    """pi_hat in train: independent normals around psi_tgt^T w_tgt with std policy_noise_scale * sqrt(psi^T Sigma psi)."""
    model = small_model(IdentityEnv(3, ep_length=10), policy_noise_scale=0.3, seed=0)
    model.learn(40)
    seen = []

    def recording(q_values, q_stds, n_samples):
        seen.append((q_values, q_stds, n_samples))
        return thompson_probabilities(q_values, q_stds, n_samples)

    monkeypatch.setattr("sb3_bdqn.su.su.thompson_probabilities", recording)
    buffer = model.replay_buffer
    assert buffer is not None
    np.random.seed(1)  # the replay samples with numpy's global generator
    model.train(gradient_steps=1, batch_size=16)
    np.random.seed(1)
    data = buffer.sample(16)
    with th.no_grad():
        psi = model.su_net_target.successor_features(data.next_observations)
    q_values, q_stds, n_samples = seen[0]
    assert n_samples == 8
    assert th.allclose(q_values, psi @ model.su_net_target.reward_weights)
    assert th.allclose(q_stds, 0.3 * model.policy.posterior.q_std(psi).float())
    # and the losses train every piece of the network: torso, phi, psi and w
    before = deepcopy(model.su_net.state_dict())
    model.learn(40)
    after = model.su_net.state_dict()
    assert all(not th.equal(before[key], after[key]) for key in before), [k for k in before if th.equal(before[k], after[k])]


@pytest.mark.parametrize("reward_loss", ["mse", "huber"])
def test_loss_options(reward_loss):
    """
    reward_loss picks the reward regression's loss; detach_reward_features=False (the Atari code) lets the
    successor-feature loss train phi through the phi(s, a) term of its target, leaving every loss value unchanged.
    """
    model = small_model(IdentityEnv(3, ep_length=10), seed=0, reward_loss=reward_loss)
    model.learn(40)
    assert model.replay_buffer is not None
    data = model.replay_buffer.sample(16)
    phi_weights = [p for name, p in model.su_net.named_parameters() if name.startswith("phi_net")]

    def losses_and_phi_gradient(detach: bool) -> tuple[list[float], list[th.Tensor]]:
        model.detach_reward_features = detach
        th.manual_seed(3)  # the same pi_hat draws
        losses = model.losses(data)
        gradients = th.autograd.grad(losses[1], phi_weights, allow_unused=True, materialize_grads=True)
        return [float(loss.detach()) for loss in losses], list(gradients)

    detached, detached_gradient = losses_and_phi_gradient(True)
    trained, trained_gradient = losses_and_phi_gradient(False)
    assert detached == trained
    assert all((gradient == 0).all() for gradient in detached_gradient)
    assert any((gradient != 0).any() for gradient in trained_gradient)
    reward_part, successor_part, q_part, _, _ = model.losses(data)
    (reward_part + successor_part + q_part).backward()
    assert all(parameter.grad is None for parameter in model.su_net_target.parameters())  # targets carry no gradient
    with th.no_grad():
        phi, _ = model.su_net.features(data.observations)
        prediction = phi[th.arange(16), data.actions.long().reshape(-1)] @ model.su_net.reward_weights
    expected_loss = F.smooth_l1_loss if reward_loss == "huber" else F.mse_loss
    assert detached[0] == pytest.approx(float(expected_loss(prediction, data.rewards.reshape(-1))), rel=1e-6)
    assert float(prediction.abs().sum()) > 0  # w has trained: the prediction compared is not identically 0


def test_reward_features_active():
    """
    train/reward_features_active: the share of phi's units positive on some observation of the batch. Once the head's
    output ReLU is off on every observation it is 0, and the reward loss gives the head and w no gradient.
    """
    model = small_model(IdentityEnv(3, ep_length=10), seed=0)
    model.learn(40)
    assert model.replay_buffer is not None
    data = model.replay_buffer.sample(16)
    with th.no_grad():
        phi, _ = model.su_net.features(data.observations)
    active = model.losses(data)[4]
    assert 0 < active.item() == (phi.flatten(1) > 0).any(dim=0).float().mean().item()
    model.train(gradient_steps=2, batch_size=16)
    assert 0 < model.logger.name_to_value["train/reward_features_active"] <= 1
    output = [layer for layer in model.su_net.phi_net if isinstance(layer, nn.Linear)][-1]
    with th.no_grad():
        output.bias.fill_(-1e3)
    reward_loss, *_, active = model.losses(data)
    assert active.item() == 0
    gradients = th.autograd.grad(reward_loss, [*output.parameters(), model.su_net.reward_weights])
    assert all((gradient == 0).all() for gradient in gradients)


def test_predict_semantics():
    model = small_model(IdentityEnv(3), seed=0)
    su_net, posterior = model.su_net, model.policy.posterior
    with th.no_grad():
        su_net.torso[0].weight.copy_(th.eye(16, 3))  # h(s) = one-hot s
        su_net.torso[0].bias.zero_()
        su_net.psi_net.weight.zero_()
        # psi(s, a)_j = 1 iff j == a, for every s (h(s) is one-hot)
        for action in range(3):
            su_net.psi_net.weight[action * 8 + action, :3] = 1.0
        su_net.reward_weights.copy_(th.tensor([1.0, 0, 0, 0, 0, 0, 0, 0]))  # the mean prefers action 0
    posterior.thompson_noise.copy_(th.tensor([[-5.0, 0, 3.0, 0, 0, 0, 0, 0]]))  # the draw prefers action 2
    obs = np.array([0, 1, 2])
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], 0)
    for _ in range(10):  # no dithering: a fixed function of the current draw
        np.testing.assert_array_equal(model.predict(obs, deterministic=False)[0], 2)


def test_per_episode_draws():
    """Default schedule: one draw per episode, redrawn exactly when the episode ends (Deep Sea: every N steps)."""
    model = small_model(DeepSea(size=4), seed=0)
    seen: list[bool] = []

    class Watch(BaseCallback):
        def _on_training_start(self) -> None:
            self.before = self.model.policy.posterior.thompson_noise.clone()

        def _on_step(self) -> bool:
            now = self.model.policy.posterior.thompson_noise
            seen.append(bool((now != self.before).any()))
            assert seen[-1] == bool(self.locals["dones"][0])
            self.before = now.clone()
            return True

    model.learn(40, callback=Watch())
    assert sum(seen) == 10 and model.n_thompson_resamples == 10


@pytest.mark.parametrize("per_episode", [False, True])
def test_interval_draws(per_episode):
    model = small_model(DeepSea(size=5), sample_interval=7, resample_on_episode_end=per_episode, seed=0)
    model.learn(70)
    # every 7 steps, plus (when on) the episode ends at 5, 10, ... that are not multiples of 7 (35 and 70 are)
    assert model.n_thompson_resamples == 10 + (14 - 2 if per_episode else 0)


def test_schedules_continue_across_learn_calls_and_save_load(tmp_path):
    # train_freq=1: learn(n) then stops at exactly n steps
    kwargs = dict(env=DeepSea(size=5), sample_interval=7, resample_on_episode_end=False, train_freq=1, seed=1)
    one_go = small_model(**kwargs)
    one_go.learn(98)
    split = small_model(**kwargs)
    split.learn(45)
    split.learn(53, reset_num_timesteps=False)
    assert split.num_timesteps == 98 and split.n_thompson_resamples == one_go.n_thompson_resamples == 14
    split.save(tmp_path / "half.zip")
    loaded = SU.load(tmp_path / "half.zip", env=DeepSea(size=5))
    assert loaded.n_thompson_resamples == 14 and int(loaded.policy.posterior.counts) == 98
    loaded.learn(28, reset_num_timesteps=False)
    # one fresh draw as the loaded model resets the env, then the schedule's 4 (at 105, 112, 119, 126)
    assert loaded.n_thompson_resamples == 19 and int(loaded.policy.posterior.counts) == 126
    # per-episode draws after loading: the episode counter of the env restarts, the draw follows the env's episodes
    per_episode = small_model(DeepSea(size=5), train_freq=1, seed=1)
    per_episode.learn(20)
    per_episode.save(tmp_path / "episodes.zip")
    again = SU.load(tmp_path / "episodes.zip", env=DeepSea(size=5))
    again.learn(20, reset_num_timesteps=False)
    assert again.n_thompson_resamples == 9  # a fresh draw at the env reset after loading, then one per episode


def test_save_load_random_parameters(tmp_path):
    """SB3's test_save_load: overwrite every stored tensor with random values, save, reload, same predictions."""
    env = DummyVecEnv([lambda: gym.make("CartPole-v1")])
    model = small_model(env, seed=0)
    model.learn(200)
    env.reset()
    observations = np.concatenate([env.step([env.action_space.sample()])[0] for _ in range(10)], axis=0)
    original = deepcopy(model.get_parameters())
    random_params = {
        name: params
        if "optim" in name
        else {
            key: th.rand_like(value.double()).to(value.dtype) if value.is_floating_point() else value + 3
            for key, value in params.items()
        }
        for name, params in original.items()
    }
    # a valid Cholesky factor (positive diagonal, lower triangular) so draws after loading are well defined
    random_params["policy"]["posterior.precision_cholesky"] = th.tril(
        random_params["policy"]["posterior.precision_cholesky"]
    ) + th.eye(8, dtype=th.float64)
    # and a valid Gram matrix (symmetric positive semi-definite), so the posterior refreshes after loading
    gram = random_params["policy"]["posterior.gram"]
    random_params["policy"]["posterior.gram"] = gram.mT @ gram
    model.set_parameters(random_params, exact_match=True)
    params = model.get_parameters()
    for key in original["policy"]:
        assert not th.equal(original["policy"][key], params["policy"][key]), key
    selected, _ = model.predict(observations, deterministic=True)
    stochastic, _ = model.predict(observations, deterministic=False)
    model.save(tmp_path / "model.zip")
    for device in ["cpu"] + (["cuda"] if th.cuda.is_available() else []):
        loaded = SU.load(tmp_path / "model.zip", env=env, device=device)
        assert loaded.policy.posterior.precision_cholesky.device.type == device
        new = loaded.get_parameters()
        for key in params["policy"]:
            assert th.equal(params["policy"][key], new["policy"][key].cpu()), key
            assert params["policy"][key].dtype == new["policy"][key].dtype
        np.testing.assert_array_equal(loaded.predict(observations, deterministic=True)[0], selected)
        np.testing.assert_array_equal(loaded.predict(observations, deterministic=False)[0], stochastic)
        assert loaded.n_thompson_resamples == model.n_thompson_resamples
        loaded.learn(100)


def test_policy_save_load_and_to_device(tmp_path):
    model = small_model(seed=0)
    model.learn(100)
    model.policy.save(tmp_path / "policy.pth")
    policy = SUPolicy.load(tmp_path / "policy.pth")
    obs = np.random.default_rng(0).normal(size=(7, 4)).astype(np.float32)
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    assert th.equal(policy.posterior.thompson_noise, model.policy.posterior.thompson_noise)
    # every posterior tensor moves with the module (checked on the meta device where no GPU is present)
    moved = model.policy.posterior.to("meta")
    assert all(buffer.device.type == "meta" for buffer in moved.buffers())


def test_load_with_other_number_of_envs(tmp_path):
    model = small_model(seed=0)
    model.learn(100)
    model.save(tmp_path / "one.zip")
    loaded = SU.load(tmp_path / "one.zip", env=make_vec_env("CartPole-v1", n_envs=3))
    assert loaded.policy.posterior.thompson_noise.shape == (1, 8)  # as saved
    loaded.learn(60)
    assert loaded.policy.posterior.thompson_noise.shape == (3, 8)


def test_vec_env_one_draw_per_env():
    env = make_vec_env("CartPole-v1", n_envs=2, seed=0)
    model = small_model(env, seed=0)
    posterior = model.policy.posterior
    assert posterior.thompson_noise.shape == (2, 8)
    assert not th.allclose(posterior.thompson_noise[0], posterior.thompson_noise[1])
    # env i acts on its own draw w + eps_i
    with th.no_grad():
        su_net = model.su_net
        su_net.reward_weights.copy_(th.randn(8))
        su_net.psi_net.weight.normal_()  # psi_init=1 gives every action the same psi: ties, broken at random
        posterior.thompson_noise.copy_(th.randn(2, 8) * 3)
    model._last_obs = np.random.default_rng(0).normal(size=(2, 4)).astype(np.float32)
    with th.no_grad():
        psi = su_net.successor_features(th.as_tensor(model._last_obs))
        weights = su_net.reward_weights + posterior.thompson_noise
    expected = [int((psi[i] @ weights[i]).argmax()) for i in range(2)]
    assert model._sample_action(0, n_envs=2)[0].tolist() == expected

    ends: list[np.ndarray] = []

    class Watch(BaseCallback):
        def _on_training_start(self) -> None:
            self.before = self.model.policy.posterior.thompson_noise.clone()

        def _on_step(self) -> bool:
            now = self.model.policy.posterior.thompson_noise
            changed = (now != self.before).any(dim=1).numpy()
            # only the envs whose episode just ended were redrawn
            assert np.array_equal(changed, self.locals["dones"]), (changed, self.locals["dones"])
            ends.append(changed)
            self.before = now.clone()
            return True

    model.learn(304, callback=Watch())  # rollouts of train_freq=4 steps of 2 transitions
    assert model.num_timesteps == 304 and int(posterior.counts) == 304  # one BLR observation per transition
    assert np.stack(ends).any(axis=0).all() and model.n_thompson_resamples == int(np.stack(ends).sum())


@pytest.mark.parametrize(
    "policy,make_env,policy_kwargs",
    [
        (
            "CnnPolicy",
            lambda: FakeImageEnv(screen_height=40, screen_width=40, n_channels=1, discrete=True),
            dict(features_extractor_kwargs=dict(features_dim=32)),
        ),
        ("MultiInputPolicy", lambda: SimpleMultiObsEnv(random_start=False), {}),
    ],
)
def test_cnn_and_dict_observations(policy, make_env, policy_kwargs):
    """
    SU on images (CnnPolicy) and on dict observations (MultiInputPolicy): one gradient step per 4 env steps, which
    moves the features extractor and the psi head; predict gives one action of the action space per observation.
    """
    env = make_env()
    model = SU(policy, env, seed=0, **{**SMALL, "policy_kwargs": policy_kwargs})
    initial = {name: parameter.detach().clone() for name, parameter in model.su_net.named_parameters()}
    model.learn(32)
    assert model.num_timesteps == 32 and model._n_updates == 32 // SMALL["train_freq"]
    moved = {
        name.split(".")[0] for name, parameter in model.su_net.named_parameters() if not th.equal(parameter, initial[name])
    }
    assert {"features_extractor", "psi_net"} <= moved
    observations = [env.observation_space.sample() for _ in range(3)]
    if isinstance(env.observation_space, gym.spaces.Dict):
        batch = {key: np.stack([obs[key] for obs in observations]) for key in env.observation_space.spaces}
    else:
        batch = np.stack(observations)
    for deterministic in (True, False):
        actions, _ = model.predict(batch, deterministic=deterministic)
        assert actions.shape == (3,) and all(env.action_space.contains(int(action)) for action in actions)
        action, _ = model.predict(observations[0], deterministic=deterministic)
        assert action.shape == () and env.action_space.contains(int(action))


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(prior_variance=0.0), "prior_variance"),
        (dict(prior_variance=float("nan")), "prior_variance"),
        (dict(noise_variance=-1.0), "noise_variance"),
        (dict(covariance_scale=-0.1), "covariance_scale"),
        (dict(policy_noise_scale=float("inf")), "policy_noise_scale"),
        (dict(posterior_decay=1.0), "posterior_decay"),
        (dict(sample_interval=0), "sample_interval"),
        (dict(sample_interval=2.5), "sample_interval"),
        (dict(sample_interval=None, resample_on_episode_end=False), "resample_on_episode_end"),
        (dict(n_policy_samples=0), "n_policy_samples"),
        (dict(batch_size=0), "batch_size"),
        (dict(target_update_interval=0), "target_update_interval"),
        (dict(gamma=1.5), "gamma"),
        (dict(policy_kwargs=dict(reward_features_dim=0)), "reward_features_dim"),
        (dict(policy_kwargs=dict(net_arch=[16, 0])), "net_arch"),
        (dict(policy_kwargs=dict(normalize_reward_features="per_state")), "normalize_reward_features"),
        (dict(reward_loss="l1"), "reward_loss"),
        (dict(detach_reward_features=0), "detach_reward_features"),
        (dict(policy_kwargs=dict(normalize_reward_features=1)), "normalize_reward_features"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SU("MlpPolicy", "CartPole-v1", **kwargs)


def test_episode_train_freq_with_several_envs():
    """
    ``train_freq=(2, "episode")`` with two envs: a rollout (then its gradient steps) lasts until two episodes have
    ended, counted over both envs, two ending at the same step included (``(1, "episode")``: tests/test_su_defaults.py).
    """
    # episodes of 3 and 5 steps: they end at steps 3, 5 | 6, 9 | 10, 12 | 15 (both) | 18, 20
    env = DummyVecEnv([lambda: IdentityEnv(2, ep_length=3), lambda: IdentityEnv(2, ep_length=5)])
    model = small_model(env, train_freq=(2, "episode"), gradient_steps=3, target_update_interval=2, seed=0)
    rollout_ends, train_calls = [], []

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            rollout_ends.append(self.n_calls)

    train = model.train

    def recording_train(gradient_steps: int, batch_size: int = 100) -> None:
        train_calls.append((model.num_timesteps, gradient_steps))
        train(gradient_steps=gradient_steps, batch_size=batch_size)

    model.train = recording_train
    model.learn(40, callback=Record())
    assert rollout_ends == [5, 9, 12, 15, 20]
    assert train_calls == [(2 * step, 3) for step in rollout_ends]
    assert model._n_updates == 3 * len(rollout_ends)


def test_non_discrete_action_space_is_refused():
    with pytest.raises(AssertionError, match="Discrete"):
        SU("MlpPolicy", "Pendulum-v1")


DEEP_SEA_SIZE = 10
EPISODE_BUDGET = 300
TREASURES_REQUIRED = 10


def random_play_probability(
    size: int = DEEP_SEA_SIZE, episodes: int = EPISODE_BUDGET, hits: int = TREASURES_REQUIRED
) -> float:
    """P(at least ``hits`` treasures in ``episodes`` episodes) for any policy that is uniform per episode: Binomial(2^-N)."""
    p = 2.0**-size
    return sum(math.comb(episodes, k) * p**k * (1 - p) ** (episodes - k) for k in range(hits, episodes + 1))


def test_su_reaches_the_deep_sea_treasure_repeatedly():
    """
    SU with the authors' Deep Sea settings reaches the treasure of DeepSea(10) (bsuite's mapping) at least 10 times
    within 300 episodes, then its greedy (mean) policy collects it; training stops at the 10th treasure.

    Any policy that is uniform per episode (BDQN measured like one on Deep Sea) reaches it with probability 2^-10 per
    episode: 10 hits in 300 episodes have probability ``random_play_probability()`` = 8.5e-13 (expected hits 0.29;
    one hit or more: 0.25). Measured here (one core, seeds 0-13): the 10th treasure came after 82 to 198 episodes
    (median ~145), the greedy policy then scored 0.99 on the 8 seeds checked; seed 3 (83 episodes) keeps this test ~15 s.
    """
    assert random_play_probability() < 1e-12

    class StopAtTreasures(BaseCallback):
        treasures = 0

        def _on_step(self) -> bool:
            self.treasures += sum(
                int(info.get("treasure", 0))
                for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True)
                if done
            )
            return self.treasures < TREASURES_REQUIRED

    env = Monitor(DeepSea(size=DEEP_SEA_SIZE))
    model = SU("MlpPolicy", env, seed=3, **deepcopy(SU_DEEP_SEA_KWARGS))
    stop = StopAtTreasures()
    model.learn(DEEP_SEA_SIZE * EPISODE_BUDGET, callback=stop)
    episodes = len(env.get_episode_rewards())
    assert stop.treasures >= TREASURES_REQUIRED, f"{stop.treasures} treasures in {episodes} episodes"
    # once found, the mean policy goes for it: the greedy evaluation reaches the treasure
    evaluation = DeepSea(size=DEEP_SEA_SIZE)
    obs, _ = evaluation.reset()
    total = 0.0
    for _ in range(DEEP_SEA_SIZE):
        obs, reward, *_ = evaluation.step(model.predict(obs, deterministic=True)[0])
        total += float(reward)
    assert total > 0.9
