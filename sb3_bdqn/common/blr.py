"""
Per-action Bayesian linear regression (BLR), the last layer of BDQN.

Everything here is pure torch and stateless apart from :class:`BLRStatistics`, so it can be checked
against a closed-form reference. For each action ``a`` with feature matrix ``Phi_a`` (rows are samples)
and targets ``y_a``, Eq. 5 of the paper gives the posterior

    Xi_a = (Phi_a^T Phi_a / s_eps^2 + I / s^2)^-1,      mean_a = Xi_a Phi_a^T y_a / s_eps^2,

with prior variance ``s^2`` and noise variance ``s_eps^2``. The precision ``Xi_a^-1`` is factorised by
Cholesky (``Xi_a^-1 = L_a L_a^T``); the mean comes from ``cholesky_solve`` and samples from one
triangular solve ``L_a^T x = z`` (``Cov(x) = Xi_a``), so no inverse is ever formed.
"""

import warnings

import torch as th


class NonFiniteStatisticsError(ValueError):
    """Raised when features or targets fed to the posterior contain NaN or inf."""


class BLRStatistics:
    """
    Sufficient statistics of a per-action BLR, accumulated chunk by chunk in float64.

    Memory is ``|A| * d * d`` doubles whatever the number of samples (37.7 MB for ``|A| = 18, d = 512``),
    so the B posterior samples can be streamed through in chunks.

    :param n_actions: Number of actions |A|
    :param features_dim: Feature dimension d
    :param device: Device of the accumulators (that of the features)
    """

    def __init__(self, n_actions: int, features_dim: int, device: th.device | str = "cpu") -> None:
        self.n_actions = n_actions
        self.features_dim = features_dim
        # Phi_a^T Phi_a, Phi_a^T y_a, y_a^T y_a and D_a for every action a
        self.gram = th.zeros(n_actions, features_dim, features_dim, dtype=th.float64, device=device)
        self.feature_target = th.zeros(n_actions, features_dim, dtype=th.float64, device=device)
        self.target_square: th.Tensor | None = th.zeros(n_actions, dtype=th.float64, device=device)
        self.counts = th.zeros(n_actions, dtype=th.long, device=device)

    @classmethod
    def of(
        cls, gram: th.Tensor, feature_target: th.Tensor, counts: th.Tensor, target_square: th.Tensor | None = None
    ) -> "BLRStatistics":
        """
        Statistics over existing accumulators (updates land in them), e.g. a module's registered buffers.

        :param gram: ``Phi_a^T Phi_a``, float64, shape (|A|, d, d)
        :param feature_target: ``Phi_a^T y_a``, float64, shape (|A|, d)
        :param counts: ``D_a``, integer, shape (|A|,)
        :param target_square: ``y_a^T y_a``, float64, shape (|A|,); None leaves it untracked (only
            :func:`residual_variance` reads it)
        """
        stats = cls.__new__(cls)
        stats.n_actions, stats.features_dim = gram.shape[0], gram.shape[-1]
        stats.gram, stats.feature_target, stats.counts = gram, feature_target, counts
        stats.target_square = target_square
        return stats

    def decay(self, factor: float) -> None:
        """
        Exponential forgetting: scale what was accumulated so far by ``factor`` (``counts`` stay the raw numbers).

        :param factor: Weight of the past, in (0, 1]
        """
        if not 0.0 < factor <= 1.0:
            raise ValueError(f"the decay factor must lie in (0, 1], got {factor}")
        if factor < 1.0:
            self.gram.mul_(factor)
            self.feature_target.mul_(factor)
            if self.target_square is not None:
                self.target_square.mul_(factor)

    def update(self, features: th.Tensor, actions: th.Tensor | None, targets: th.Tensor, check_finite: bool = True) -> None:
        """
        Add a chunk of samples.

        :param features: Features phi(x), shape (N, d)
        :param actions: Actions taken, integer shape (N,); None for a single regression (``n_actions == 1``)
        :param targets: Regression targets y, shape (N,)
        :param check_finite: Refuse NaN and inf here (one device synchronisation per call); False leaves the check to
            the caller, e.g. on the accumulated statistics before they are factorised
        :raises NonFiniteStatisticsError: if features or targets contain NaN or inf (with ``check_finite``)
        """
        features = features.detach().to(th.float64)
        targets = targets.detach().reshape(-1).to(th.float64)
        if features.ndim != 2 or features.shape[1] != self.features_dim:
            raise ValueError(f"features must have shape (N, {self.features_dim}), got {tuple(features.shape)}")
        if not (features.shape[0] == targets.shape[0] and (actions is None or actions.numel() == targets.shape[0])):
            raise ValueError("features, actions and targets must have the same number of samples")
        if check_finite and not bool(th.isfinite(features).all() & th.isfinite(targets).all()):
            raise NonFiniteStatisticsError("non-finite features or targets in the posterior statistics")
        if actions is None:
            # One regression (SU's reward model), often fed one sample per environment step: no grouping needed.
            if self.n_actions != 1:
                raise ValueError(f"actions are needed with {self.n_actions} regressions (n_actions)")
            self.gram[0].addmm_(features.T, features)
            self.feature_target[0].addmv_(features.T, targets)
            if self.target_square is not None:
                self.target_square[0] += targets.square().sum()
            self.counts += features.shape[0]
            return
        actions = actions.detach().reshape(-1).long()
        # Group the samples by action with one sort, then one GEMM per action (no loop over samples).
        order = th.argsort(actions, stable=True)
        counts = th.bincount(actions, minlength=self.n_actions)
        if counts.numel() > self.n_actions:
            raise ValueError(f"actions must lie in [0, {self.n_actions}), got max {int(actions.max())}")
        features, targets = features[order], targets[order]
        for action, (phi, y) in enumerate(zip(features.split(counts.tolist()), targets.split(counts.tolist()), strict=True)):
            if phi.shape[0] > 0:
                self.gram[action].addmm_(phi.T, phi)
                self.feature_target[action].addmv_(phi.T, y)
                if self.target_square is not None:
                    self.target_square[action] += y.square().sum()
        self.counts += counts


def cholesky_with_jitter(matrix: th.Tensor, max_tries: int = 6) -> th.Tensor:
    """
    Lower Cholesky factor of a batch of symmetric positive definite matrices.

    When a factorisation fails (round-off can make a badly scaled matrix indefinite), jitter
    ``eps * mean(diag)`` is added to the failing matrices, growing tenfold per try from ``eps = 1e-10``,
    and a warning names the jitter that worked.

    :param matrix: Matrices of shape (..., d, d)
    :param max_tries: How many jitter levels to try before giving up
    :return: Lower-triangular ``L`` with ``L L^T = matrix (+ jitter I)``
    :raises torch.linalg.LinAlgError: if even the largest jitter fails
    """
    chol, info = th.linalg.cholesky_ex(matrix)
    if not bool((info > 0).any()):
        return chol
    eye = th.eye(matrix.shape[-1], dtype=matrix.dtype, device=matrix.device)
    scale = matrix.diagonal(dim1=-2, dim2=-1).abs().mean(dim=-1)[..., None, None].clamp_min(th.finfo(matrix.dtype).tiny)
    for attempt in range(max_tries):
        jitter = 1e-10 * 10**attempt
        failed = info > 0
        retry, retry_info = th.linalg.cholesky_ex(matrix[failed] + jitter * scale[failed] * eye)
        chol[failed] = retry
        info[failed] = retry_info
        if not bool((info > 0).any()):
            warnings.warn(
                "Cholesky factorisation of the BLR precision failed; "
                f"succeeded after adding {jitter:g} * mean(diag) to the diagonal"
            )
            return chol
    raise th.linalg.LinAlgError("Cholesky factorisation of the BLR precision failed even with jitter")


def posterior(
    stats: BLRStatistics,
    prior_variance: float,
    noise_variance: float,
) -> tuple[th.Tensor, th.Tensor]:
    """
    Posterior of every action's weights (Eq. 5), in float64.

    :param stats: Accumulated statistics
    :param prior_variance: Prior variance s^2 of each weight
    :param noise_variance: Noise variance s_eps^2 of the targets
    :return: ``(mean, precision_cholesky)``, shapes (|A|, d) and (|A|, d, d); ``precision_cholesky``
        is the lower Cholesky factor of ``Xi_a^-1`` for every action
    """
    if prior_variance <= 0 or noise_variance <= 0:
        raise ValueError(f"variances must be positive, got prior {prior_variance} and noise {noise_variance}")
    precision = stats.gram / noise_variance
    precision.diagonal(dim1=-2, dim2=-1).add_(1.0 / prior_variance)  # in place: one |A| d^2 temporary, not three
    chol = cholesky_with_jitter(precision)
    mean = th.cholesky_solve((stats.feature_target / noise_variance).unsqueeze(-1), chol).squeeze(-1)
    return mean, chol


def residual_variance(stats: BLRStatistics, mean: th.Tensor) -> th.Tensor | None:
    """
    Least-squares estimate of the noise variance from the residuals of the posterior means, pooled over the actions
    with more samples than features: ``sum_a |y_a - Phi_a mean_a|^2 / sum_a (D_a - d)``, the residual sum of squares
    over the residual degrees of freedom of an unregularised fit (the empirical-Bayes estimate of ``s_eps^2`` given
    the means). Each residual sum comes from the statistics alone, ``y^T y - 2 mean^T Phi^T y + mean^T Phi^T Phi
    mean``, in float64. Residuals below the float32 round-off of the targets are not measurable: the estimate is at
    least ``eps_float32 * mean(y^2)``, so that it is always a valid (positive) noise variance.

    Meant for statistics built from scratch (``counts`` are not decayed by :meth:`BLRStatistics.decay`).

    :param stats: Accumulated statistics
    :param mean: Posterior means, shape (|A|, d)
    :return: The estimate, a float64 scalar tensor, or None where the data say nothing about the noise: no residual
        degree of freedom (every action has at most d samples) or all targets 0
    :raises ValueError: if the statistics do not track ``y^T y`` (made by :meth:`BLRStatistics.of` without it)
    """
    if stats.target_square is None:
        raise ValueError("residual_variance needs statistics that track target_square (y^T y)")
    mean = mean.to(th.float64)
    identified = stats.counts > stats.features_dim
    if not bool(identified.any()) or not bool(stats.target_square[identified].sum() > 0):
        return None
    degrees_of_freedom = (stats.counts[identified] - stats.features_dim).sum()
    fitted_square = th.einsum("ad,ade,ae->a", mean, stats.gram, mean)
    residual_sum = stats.target_square - 2 * (mean * stats.feature_target).sum(dim=-1) + fitted_square
    resolution = th.finfo(th.float32).eps * stats.target_square[identified].sum() / stats.counts[identified].sum()
    return th.maximum(residual_sum[identified].sum() / degrees_of_freedom, resolution)


def prior_share(stats: BLRStatistics, prior_variance: float, noise_variance: float) -> th.Tensor:
    """
    Share of the prior in each action's posterior precision, ``tr(I / s^2) / tr(Xi_a^-1)``.

    Near 1 the data barely move the posterior: the mean is shrunk towards 0, most for the actions
    with the fewest samples, so greedy and Thompson choices favour the most-taken action whenever
    values are positive. A diagnostic for ``prior_variance`` being too small for the feature scale.

    :param stats: Accumulated statistics
    :param prior_variance: Prior variance s^2 of each weight
    :param noise_variance: Noise variance s_eps^2 of the targets
    :return: Shares in (0, 1], float64, shape (|A|,)
    """
    prior_trace = stats.features_dim / prior_variance
    data_trace = stats.gram.diagonal(dim1=-2, dim2=-1).sum(dim=-1) / noise_variance
    return prior_trace / (prior_trace + data_trace)


def prior_cholesky(n_actions: int, features_dim: int, prior_variance: float, device: th.device | str = "cpu") -> th.Tensor:
    """Cholesky factor of the prior precision ``I / s^2`` for every action, shape (|A|, d, d)."""
    eye = th.eye(features_dim, dtype=th.float64, device=device)
    return (eye / prior_variance**0.5).expand(n_actions, features_dim, features_dim).clone()


def sample_weights(
    mean: th.Tensor,
    precision_cholesky: th.Tensor,
    n_samples: int,
    covariance_scale: float = 1.0,
    generator: th.Generator | None = None,
) -> th.Tensor:
    """
    Draw weights ``W ~ N(mean, covariance_scale * Xi)`` for every action.

    :param mean: Posterior means, shape (|A|, d)
    :param precision_cholesky: Lower Cholesky factors of the precisions, shape (|A|, d, d)
    :param n_samples: Number of independent draws
    :param covariance_scale: Factor on the covariance (1 in the paper, 1e-3 in the authors' code)
    :param generator: Optional random generator
    :return: Samples in float64, shape (n_samples, |A|, d)
    """
    n_actions, dim = mean.shape
    noise = th.randn(n_samples, n_actions, dim, dtype=th.float64, device=precision_cholesky.device, generator=generator)
    # L^T x = z  =>  Cov(x) = (L L^T)^-1 = Xi; all draws of an action are the columns of one right-hand side,
    # so each factor is used once, never copied per draw.
    deviation = th.linalg.solve_triangular(precision_cholesky.mT, noise.permute(1, 2, 0), upper=True).permute(2, 0, 1)
    return mean.to(th.float64) + covariance_scale**0.5 * deviation


def predictive_std(precision_cholesky: th.Tensor, features: th.Tensor, actions: th.Tensor) -> th.Tensor:
    """
    Posterior predictive std ``sqrt(phi^T Xi_a phi)`` of each sample under its own action (Eq. 6).

    :param precision_cholesky: Lower Cholesky factors of the precisions, shape (|A|, d, d)
    :param features: Features, shape (N, d)
    :param actions: Actions, shape (N,)
    :return: Standard deviations in float64, shape (N,)
    """
    features = features.to(th.float64)
    if precision_cholesky.shape[0] == 1:
        return th.linalg.solve_triangular(precision_cholesky[0], features.T, upper=False).square().sum(dim=0).sqrt()
    actions = actions.reshape(-1).long()
    variance = th.empty(features.shape[0], dtype=th.float64, device=features.device)
    for action in range(precision_cholesky.shape[0]):
        mask = actions == action
        if bool(mask.any()):
            # L^-1 phi has squared norm phi^T L^-T L^-1 phi = phi^T Xi phi
            whitened = th.linalg.solve_triangular(precision_cholesky[action], features[mask].T, upper=False)
            variance[mask] = whitened.square().sum(dim=0)
    return variance.sqrt()
