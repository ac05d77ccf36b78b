"""SU under noise: where its Thompson draws are centred, pi_hat's joint draws, the stochastic Deep Sea."""

import io

import numpy as np
import pytest
import torch as th

from sb3_bdqn import SU
from sb3_bdqn.common import blr
from sb3_bdqn.envs import DeepSea

SMALL = dict(
    buffer_size=2_000,
    batch_size=16,
    learning_starts=0,
    train_freq=(1, "episode"),
    gradient_steps=4,
    target_update_interval=1,
    n_policy_samples=8,
    policy_kwargs=dict(net_arch=[16], reward_features_dim=8),
)


def trained(seed: int = 0) -> SU:
    """SU after 60 episodes of a noisy Deep Sea of size 5, the last step ending an episode (so Sigma is fresh)."""
    env = DeepSea(size=5, deterministic=False)
    model = SU("MlpPolicy", env, seed=seed, **SMALL)
    model.learn(5 * 60)
    return model


def test_draws_are_centred_on_the_trained_weights():
    """The acting draw is ``w + eps`` (the SGD-trained w, as in the authors' code); the BLR mean is kept beside it."""
    model = trained()
    posterior = model.policy.posterior
    expected_mean, _ = blr.posterior(posterior.statistics(), model.prior_variance, model.noise_variance)
    assert th.equal(posterior.posterior_mean, expected_mean)
    weights = model.su_net.reward_weights.detach()
    # A trained SU's w is not its BLR mean, so acting on the one is not acting on the other
    assert not th.allclose(weights.double(), expected_mean[0], atol=1e-3)

    size = 5
    cells = th.zeros(size * size, size, size)
    for index in range(size * size):
        cells[index, index // size, index % size] = 1.0
    noise = posterior.draw_noise(1, 1.0).float()
    with th.no_grad():
        actions, mean_actions, _ = model.policy.thompson_actions(cells, noise, with_mean_actions=True)
        psi = model.su_net.successor_features(cells)
    sampled = psi @ (weights + noise[0])
    chosen = sampled[th.arange(sampled.shape[0]), actions]
    assert th.all(chosen >= sampled.amax(dim=1) - 1e-6 * (1 + sampled.amax(dim=1).abs()))
    assert th.equal(mean_actions, (psi @ weights).argmax(dim=1))


def test_strict_state_dict_without_posterior_mean_raises():
    """A strict load of a policy state that lacks a tensor raises torch's RuntimeError (older files: load())."""
    model = trained()
    state = model.policy.state_dict()
    del state["posterior.posterior_mean"]
    buffer = io.BytesIO()
    th.save(state, buffer)
    buffer.seek(0)
    fresh = SU("MlpPolicy", DeepSea(size=5, deterministic=False), **SMALL)
    with pytest.raises(RuntimeError, match=r"posterior\.posterior_mean"):
        fresh.policy.load_state_dict(th.load(buffer))


@pytest.mark.parametrize("settings", ["SU_STOCHASTIC_DEEP_SEA_KWARGS", "SU_DEEP_SEA_KWARGS"])
def test_su_finds_the_treasure_of_a_stochastic_deep_sea(settings: str):
    """
    The stochastic Deep Sea configuration (and the authors' Deep Sea settings) on bsuite's stochastic Deep Sea of
    size 5 (slips and N(0, 1) reward noise) for 300 episodes: far more treasures than a uniformly random policy gets
    in the same episodes (expected 300 * 2^-5 * (4/5)^4 = 3.8 of them; measured here, same seed), and solved under
    bsuite's stochastic rule. The bound of 30 leaves a margin: both configurations find 51 or more on seeds 100-105.
    """
    import copy

    import sb3_bdqn.su
    from sb3_bdqn.envs import bsuite_solve_rule, episodes_to_solve

    size, episodes = 5, 300
    random_env = DeepSea(size=size, deterministic=False)
    random_env.reset(seed=100)
    rng = np.random.default_rng(100)
    for _ in range(episodes):
        random_env.reset()
        terminated = False
        while not terminated:
            _, _, terminated, _, _ = random_env.step(int(rng.integers(2)))
    assert random_env.denoised_return <= 15

    env = DeepSea(size=size, deterministic=False)
    bad_flags: list[int] = []

    def record(locals_: dict, _globals: dict) -> bool:
        bad_flags.extend(
            int(info["bad_episode"]) for info, done in zip(locals_["infos"], locals_["dones"], strict=True) if done
        )
        return True

    model = SU("MlpPolicy", env, seed=100, **copy.deepcopy(getattr(sb3_bdqn.su, settings)))
    model.learn(size * episodes, callback=record)
    assert len(bad_flags) == episodes
    assert env.denoised_return >= 30
    assert episodes_to_solve(bad_flags, logged_only=True, **bsuite_solve_rule(deterministic=False)) is not None


def test_joint_thompson_probabilities_match_the_closed_form():
    """With joint draws of w, P(a greedy) for two actions is Phi(mean gap / std of the gap), the gap's std being
    ``sqrt(dpsi^T Sigma dpsi)``: far from what independent marginals of the same per-action spread give."""
    from torch.distributions import Normal

    from sb3_bdqn.su.su import joint_thompson_probabilities, thompson_probabilities

    generator = th.Generator().manual_seed(0)
    dim, n_draws = 4, 200_000
    factor = th.randn(dim, dim, generator=generator, dtype=th.float64)
    covariance = factor @ factor.T / dim + 0.1 * th.eye(dim, dtype=th.float64)
    centre = th.randn(dim, generator=generator, dtype=th.float64)
    shared = th.randn(dim, generator=generator, dtype=th.float64)
    # Two actions whose successor features share most of their mass: highly correlated values
    psi = th.stack([shared + 0.1 * th.randn(dim, generator=generator, dtype=th.float64) for _ in range(2)]).unsqueeze(0)
    draws = centre + th.randn(n_draws, dim, generator=generator, dtype=th.float64) @ th.linalg.cholesky(covariance).T
    probabilities = joint_thompson_probabilities(psi, draws)[0]
    gap = psi[0, 0] - psi[0, 1]
    expected = Normal(0.0, 1.0).cdf(gap @ centre / (gap @ covariance @ gap).sqrt())
    tolerance = 5 * (0.25 / n_draws) ** 0.5  # 5 binomial standard errors
    assert abs(float(probabilities[0]) - float(expected)) < tolerance
    assert float(probabilities.sum()) == pytest.approx(1.0)
    # Independent normals with each action's own spread miss the correlation
    means = psi[0] @ centre
    stds = th.stack([(row @ covariance @ row).sqrt() for row in psi[0]])
    independent = thompson_probabilities(means.unsqueeze(0), stds.unsqueeze(0), n_draws)[0]
    assert abs(float(independent[0]) - float(expected)) > 10 * tolerance


def test_policy_draws_is_checked_and_joint_uses_the_posterior():
    """
    ``policy_draws="joint"``: pi_hat is the greedy frequency under draws ``w + beta eps``, ``eps ~ N(0, Sigma)``, so of
    covariance ``beta^2 Sigma``; beta = 0.25 (exact in binary) tells it from ``beta Sigma`` and from ``Sigma``.
    """
    scale = 0.25
    with pytest.raises(ValueError, match="policy_draws must be 'independent' or 'joint'"):
        SU("MlpPolicy", "CartPole-v1", policy_draws="correlated")
    env = DeepSea(size=5, deterministic=False)
    model = SU("MlpPolicy", env, seed=0, policy_draws="joint", policy_noise_scale=scale, **SMALL)
    model.learn(5 * 20)
    from sb3_bdqn.su.su import joint_thompson_probabilities

    observations = th.as_tensor(model.replay_buffer.observations[:50, 0])
    posterior = model.policy.posterior
    with th.no_grad():
        psi = model.su_net_target.successor_features(observations)
        weights = model.su_net_target.reward_weights
        th.manual_seed(7)
        probabilities = model.policy_probabilities(psi, weights)
        th.manual_seed(7)
        draws = weights + (scale * posterior.draw_noise(model.n_policy_samples, 1.0)).float()
    # pi_hat is the frequency of each action being greedy under the posterior draws of w
    th.testing.assert_close(probabilities, joint_thompson_probabilities(psi, draws))
    # ... which depend on Sigma: without spread they would be greedy on psi^T w
    values = psi @ weights
    maxima = (values >= values.amax(dim=1, keepdim=True) - 1e-6 * (1 + values.amax(dim=1, keepdim=True).abs())).float()
    assert not th.allclose(probabilities, maxima / maxima.sum(dim=1, keepdim=True))
