"""The BLR module against the closed form of Eq. 5, computed with numpy."""

import numpy as np
import pytest
import torch as th

from sb3_bdqn.common import blr


def numpy_posterior(features, actions, targets, n_actions, prior_variance, noise_variance):
    """Eq. 5 with explicit inverses, per action, in float64."""
    dim = features.shape[1]
    means, covariances = [], []
    for action in range(n_actions):
        phi = features[actions == action]
        y = targets[actions == action]
        covariance = np.linalg.inv(phi.T @ phi / noise_variance + np.eye(dim) / prior_variance)
        means.append(covariance @ phi.T @ y / noise_variance)
        covariances.append(covariance)
    return np.stack(means), np.stack(covariances)


def make_data(n=500, dim=6, n_actions=3, seed=0, scale=1.0):
    rng = np.random.default_rng(seed)
    features = rng.normal(size=(n, dim)) * scale
    actions = rng.integers(0, n_actions, size=n)
    true_weights = rng.normal(size=(n_actions, dim))
    targets = np.einsum("nd,nd->n", features, true_weights[actions]) + 0.1 * rng.normal(size=n)
    return features, actions, targets


def fit(features, actions, targets, n_actions, prior_variance=0.5, noise_variance=0.3, chunk=None):
    stats = blr.BLRStatistics(n_actions, features.shape[1])
    chunk = chunk or len(features)
    for start in range(0, len(features), chunk):
        stop = start + chunk
        stats.update(
            th.as_tensor(features[start:stop], dtype=th.float32),
            th.as_tensor(actions[start:stop]),
            th.as_tensor(targets[start:stop], dtype=th.float32),
        )
    return stats, *blr.posterior(stats, prior_variance, noise_variance)


@pytest.mark.parametrize("prior_variance,noise_variance", [(0.5, 0.3), (0.001, 1.0), (10.0, 10.0)])
def test_mean_and_covariance_match_closed_form(prior_variance, noise_variance):
    features, actions, targets = make_data()
    # the statistics see float32 inputs: compare with the same rounding
    features32 = features.astype(np.float32).astype(np.float64)
    targets32 = targets.astype(np.float32).astype(np.float64)
    expected_mean, expected_cov = numpy_posterior(features32, actions, targets32, 3, prior_variance, noise_variance)
    _, mean, chol = fit(features, actions, targets, 3, prior_variance, noise_variance)
    assert mean.dtype == chol.dtype == th.float64
    np.testing.assert_allclose(mean.numpy(), expected_mean, rtol=1e-9, atol=1e-10)
    covariance = th.cholesky_inverse(chol).numpy()  # test-side only: (L L^T)^-1
    np.testing.assert_allclose(covariance, expected_cov, rtol=1e-9, atol=1e-12)
    # L is lower triangular and factorises the precision
    np.testing.assert_allclose(np.triu(chol.numpy(), 1), 0.0)


def test_per_action_split_and_counts():
    features, actions, targets = make_data(n=300, n_actions=4)
    stats, mean, _ = fit(features, actions, targets, 4)
    np.testing.assert_array_equal(stats.counts.numpy(), np.bincount(actions, minlength=4))
    for action in range(4):
        phi = features[actions == action].astype(np.float32).astype(np.float64)
        np.testing.assert_allclose(stats.gram[action].numpy(), phi.T @ phi, rtol=1e-12)
    # an action never taken keeps the prior: zero mean, precision I / s^2
    actions_without_3 = np.where(actions == 3, 0, actions)
    _, mean, chol = fit(features, actions_without_3, targets, 4, prior_variance=0.25)
    np.testing.assert_allclose(mean[3].numpy(), 0.0)
    np.testing.assert_allclose(chol[3].numpy(), np.eye(features.shape[1]) / 0.5)


def test_chunking_invariance():
    features, actions, targets = make_data(n=1000)
    _, mean_full, chol_full = fit(features, actions, targets, 3)
    _, mean_chunked, chol_chunked = fit(features, actions, targets, 3, chunk=77)
    np.testing.assert_allclose(mean_chunked.numpy(), mean_full.numpy(), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(chol_chunked.numpy(), chol_full.numpy(), rtol=1e-10, atol=1e-12)


def test_sample_moments_match_posterior():
    th.manual_seed(0)
    features, actions, targets = make_data(n=200, dim=4)
    _, mean, chol = fit(features, actions, targets, 3, prior_variance=1.0, noise_variance=1.0)
    covariance = th.cholesky_inverse(chol)
    n = 40_000
    for scale in (1.0, 0.001):
        draws = blr.sample_weights(mean, chol, n, covariance_scale=scale)
        assert draws.shape == (n, 3, 4)
        centred = draws - draws.mean(dim=0)
        empirical_cov = th.einsum("nai,naj->aij", centred, centred) / (n - 1)
        std = (scale * covariance.diagonal(dim1=-2, dim2=-1)).sqrt()
        # mean within 5 standard errors, covariance within 5% of its scale
        assert th.all((draws.mean(dim=0) - mean).abs() < 5 * std / n**0.5)
        assert th.allclose(empirical_cov, scale * covariance, atol=0.05 * float((scale * covariance).abs().max()))


def test_rank_deficient_features():
    # 4-dim features living in a 2-dim subspace, and fewer samples than dimensions for one action
    rng = np.random.default_rng(1)
    basis = rng.normal(size=(2, 4))
    features = rng.normal(size=(50, 2)) @ basis
    actions = np.r_[np.zeros(47, dtype=int), np.ones(3, dtype=int)]
    targets = rng.normal(size=50)
    _, mean, chol = fit(features, actions, targets, 2, prior_variance=0.001, noise_variance=1.0)
    features32 = features.astype(np.float32).astype(np.float64)
    targets32 = targets.astype(np.float32).astype(np.float64)
    expected_mean, expected_cov = numpy_posterior(features32, actions, targets32, 2, 0.001, 1.0)
    assert th.isfinite(mean).all() and th.isfinite(chol).all()
    np.testing.assert_allclose(mean.numpy(), expected_mean, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(th.cholesky_inverse(chol).numpy(), expected_cov, rtol=1e-8, atol=1e-14)


def test_badly_scaled_features():
    # features spanning 12 orders of magnitude across dimensions
    features, actions, targets = make_data(n=400, dim=5)
    features = features * np.array([1e-6, 1e-3, 1.0, 1e3, 1e6])
    _, mean, chol = fit(features, actions, targets, 3, prior_variance=0.001, noise_variance=1.0)
    features32 = features.astype(np.float32).astype(np.float64)
    targets32 = targets.astype(np.float32).astype(np.float64)
    expected_mean, _ = numpy_posterior(features32, actions, targets32, 3, 0.001, 1.0)
    assert th.isfinite(mean).all() and th.isfinite(chol).all()
    # the precision has condition number ~1e15: compare predictions, the well-determined quantity
    np.testing.assert_allclose(features32 @ mean.numpy().T, features32 @ expected_mean.T, rtol=1e-5, atol=1e-6)


def test_jitter_retry_warns_and_recovers():
    # numerically indefinite by a hair: eigenvalues 1 and -1e-13
    vectors = th.linalg.qr(th.randn(2, 2, dtype=th.float64, generator=th.Generator().manual_seed(0)))[0]
    bad = vectors @ th.diag(th.tensor([1.0, -1e-13], dtype=th.float64)) @ vectors.T
    good = th.eye(2, dtype=th.float64)
    with pytest.warns(UserWarning, match="jitter|diagonal"):
        chol = blr.cholesky_with_jitter(th.stack([good, bad]))
    assert th.isfinite(chol).all()
    np.testing.assert_allclose(chol[0].numpy(), np.eye(2))  # the matrix that factorised is untouched
    with pytest.raises(th.linalg.LinAlgError):
        blr.cholesky_with_jitter(-th.eye(2, dtype=th.float64).unsqueeze(0))


def test_non_finite_statistics_raise():
    stats = blr.BLRStatistics(2, 3)
    features = th.ones(4, 3)
    features[1, 2] = float("nan")
    with pytest.raises(blr.NonFiniteStatisticsError):
        stats.update(features, th.tensor([0, 1, 0, 1]), th.zeros(4))
    with pytest.raises(blr.NonFiniteStatisticsError):
        stats.update(th.ones(4, 3), th.tensor([0, 1, 0, 1]), th.tensor([0.0, float("inf"), 0.0, 0.0]))
    with pytest.raises(ValueError, match="actions"):
        stats.update(th.ones(2, 3), th.tensor([0, 5]), th.zeros(2))
    assert int(stats.counts.sum()) == 0  # nothing was added


def test_single_regression_without_actions():
    """``actions=None`` (one regression, SU's rewards): the same statistics and posterior as action 0 of every row."""
    features, _, targets = (th.as_tensor(array) for array in make_data(n=50))
    single = blr.BLRStatistics(1, features.shape[1])
    for chunk in range(0, 50, 7):
        single.update(features[chunk : chunk + 7], None, targets[chunk : chunk + 7])
    expected_mean, expected_cov = numpy_posterior(
        features.numpy(), np.zeros(50, dtype=int), targets.numpy(), 1, prior_variance=0.5, noise_variance=0.3
    )
    mean, chol = blr.posterior(single, 0.5, 0.3)
    np.testing.assert_allclose(mean.numpy(), expected_mean, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(th.cholesky_inverse(chol[0]).numpy(), expected_cov[0], rtol=1e-6, atol=1e-9)
    assert int(single.counts) == 50
    queries = features[:5].double()
    std = blr.predictive_std(chol, queries, th.zeros(5, dtype=th.long)).numpy()
    np.testing.assert_allclose(std, np.sqrt(np.einsum("nd,de,ne->n", queries.numpy(), expected_cov[0], queries.numpy())))
    with pytest.raises(ValueError, match="n_actions"):
        blr.BLRStatistics(2, 3).update(th.ones(2, 3), None, th.zeros(2))
    with pytest.raises(blr.NonFiniteStatisticsError):
        single.update(th.full((1, features.shape[1]), float("nan")), None, th.zeros(1))
    assert int(single.counts) == 50


def test_decay_scales_the_past_only():
    stats = blr.BLRStatistics(2, 3)
    stats.update(th.ones(2, 3), th.tensor([0, 1]), th.tensor([1.0, 2.0]))
    stats.decay(0.5)
    stats.update(th.ones(1, 3), th.tensor([0]), th.tensor([4.0]))
    assert th.allclose(stats.gram[0], th.full((3, 3), 1.5, dtype=th.float64))
    assert th.allclose(stats.feature_target, th.tensor([[4.5] * 3, [1.0] * 3], dtype=th.float64))
    assert stats.counts.tolist() == [2, 1]
    with pytest.raises(ValueError, match="decay"):
        stats.decay(0.0)


def test_predictive_std_matches_closed_form():
    features, actions, targets = make_data(n=300)
    _, _, chol = fit(features, actions, targets, 3)
    covariance = th.cholesky_inverse(chol).numpy()
    queries = np.random.default_rng(3).normal(size=(20, features.shape[1]))
    query_actions = np.arange(20) % 3
    expected = np.sqrt(np.einsum("ni,nij,nj->n", queries, covariance[query_actions], queries))
    std = blr.predictive_std(chol, th.as_tensor(queries), th.as_tensor(query_actions))
    np.testing.assert_allclose(std.numpy(), expected, rtol=1e-9)


def test_prior_share_matches_closed_form():
    features, actions, targets = make_data(n=300, dim=4, scale=2.0)
    prior_variance, noise_variance = 0.01, 0.5
    stats, _, _ = fit(features, actions, targets, 3, prior_variance, noise_variance)
    features32 = features.astype(np.float32).astype(np.float64)
    expected = []
    for action in range(3):
        phi = features32[actions == action]
        data_trace = np.trace(phi.T @ phi) / noise_variance
        expected.append(4 / prior_variance / (4 / prior_variance + data_trace))
    share = blr.prior_share(stats, prior_variance, noise_variance)
    np.testing.assert_allclose(share.numpy(), expected, rtol=1e-10)
    # without data the prior is all there is; more data means a smaller share
    assert blr.prior_share(blr.BLRStatistics(3, 4), prior_variance, noise_variance).tolist() == [1.0, 1.0, 1.0]
    assert (blr.prior_share(stats, 1.0, noise_variance) < share).all()


def test_residual_variance_matches_closed_form():
    features, actions, targets = make_data(n=600, dim=5)
    stats, mean, _ = fit(features, actions, targets, 3)
    features32 = features.astype(np.float32).astype(np.float64)
    targets32 = targets.astype(np.float32).astype(np.float64)
    means = mean.numpy()
    residuals = targets32 - np.einsum("nd,nd->n", features32, means[actions])
    degrees_of_freedom = sum(int((actions == a).sum()) - 5 for a in range(3))
    estimate = blr.residual_variance(stats, mean)
    assert estimate is not None and estimate.dtype == th.float64
    np.testing.assert_allclose(float(estimate), np.square(residuals).sum() / degrees_of_freedom, rtol=1e-9)
    # The data's noise is N(0, 0.1^2): 600 samples pin its variance to within a few tens of percent.
    assert 0.006 < float(estimate) < 0.014


def test_residual_variance_without_evidence_is_none():
    # At most d samples per action: an exact fit, no residual degree of freedom.
    features, actions, targets = make_data(n=12, dim=6, n_actions=2)
    stats, mean, _ = fit(features, np.arange(12) % 2, targets, 2)
    assert blr.residual_variance(stats, mean) is None
    # All targets 0 say nothing about the noise.
    stats, mean, _ = fit(features, actions, np.zeros(12), 2)
    assert blr.residual_variance(stats, mean) is None


def test_residual_variance_of_an_exact_fit_is_the_float32_resolution():
    features, actions, _ = make_data(n=300, dim=4)
    targets = features @ np.arange(1.0, 5.0)  # no noise: a (nearly unregularised) fit leaves only round-off
    stats, mean, _ = fit(features, actions, targets, 3, prior_variance=1e8, noise_variance=1.0)
    resolution = np.finfo(np.float32).eps * float(stats.target_square.sum()) / 300
    assert float(blr.residual_variance(stats, mean)) == pytest.approx(resolution, rel=1e-12)
    # statistics over existing accumulators without y^T y cannot give the estimate
    untracked = blr.BLRStatistics.of(stats.gram, stats.feature_target, stats.counts)
    untracked.update(th.ones(1, 4), th.tensor([0]), th.tensor([1.0]))
    with pytest.raises(ValueError, match="target_square"):
        blr.residual_variance(untracked, mean)


def test_target_square_follows_updates_and_decay():
    stats = blr.BLRStatistics(2, 3)
    stats.update(th.ones(3, 3), th.tensor([0, 1, 0]), th.tensor([1.0, 2.0, 3.0]))
    assert stats.target_square.tolist() == [10.0, 4.0]
    stats.decay(0.5)
    assert stats.target_square.tolist() == [5.0, 2.0]
    single = blr.BLRStatistics(1, 3)
    single.update(th.ones(2, 3), None, th.tensor([2.0, 2.0]))
    assert single.target_square.tolist() == [8.0]
