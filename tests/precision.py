"""
Rounding-error bounds for the numerical tests, derived from the float32 / float64 unit roundoff and the magnitudes
involved, so that a tolerance holds for every correctly rounded implementation: any CPU, any kernel (torch picks
kernels by CPU, ``ATEN_CPU_CAPABILITY``; BLAS libraries by vendor), any summation order, FMA or not.

The standard model (Higham, "Accuracy and Stability of Numerical Algorithms", 2nd ed.): each operation returns
``op(x, y) (1 + delta)``, ``|delta| <= u`` (``u = eps / 2``), and a dot product of length n, summed in any order,
has ``|fl(x^T y) - x^T y| <= gamma_n |x|^T |y|`` with ``gamma_n = n u / (1 - n u)`` (Thm 3.1 and section 3.1).
"""

import copy
import math
from collections.abc import Iterable

import numpy as np
import torch as th
from torch import nn

#: Unit roundoff of float32 and float64
U32 = float(np.finfo(np.float32).eps) / 2
U64 = float(np.finfo(np.float64).eps) / 2


def gamma(n: int, unit: float) -> float:
    """``gamma_n = n u / (1 - n u)``: the relative error bound of an n-term dot product."""
    assert n * unit < 1
    return n * unit / (1 - n * unit)


def float32_mlp_error(layers: Iterable[nn.Module], inputs: th.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """
    The value (exact up to float64 rounding) and a bound on the float32 rounding error of ``layers`` on ``inputs``.

    ``Linear`` and ``ReLU`` layers; the inputs are taken as exact (one-hot observations are). A layer
    ``y = W a + b`` computed in float32 from an input with error at most ``e`` adds at most
    ``gamma_{n+1} (|W| |a| + |b|)`` (n = fan-in, +1 for the bias) to the propagated ``|W| e``; ReLU is 1-Lipschitz
    and ``|ReLU(x)| <= |x|``, so bounds pass through it. So with the magnitudes ``m = |W| m_prev + |b|`` (from
    ``m_0 = |x|``), by induction ``e_l <= (sum_{k <= l} gamma_{n_k + 1}) m_l``: to first order in u (the second-order
    terms are below ``u^2``, far under the float64 rounding of the reference).

    :param layers: The modules applied in order
    :param inputs: Inputs, shape (N, n_0)
    :return: ``(values, errors)``, float64 arrays of the output's shape
    """
    value = inputs.detach().double()
    magnitude = value.abs()
    relative = 0.0
    for layer in layers:
        if isinstance(layer, nn.Linear):
            weight = layer.weight.detach().double()
            bias = layer.bias.detach().double() if layer.bias is not None else th.zeros(weight.shape[0], dtype=th.float64)
            value = value @ weight.T + bias
            magnitude = magnitude @ weight.abs().T + bias.abs()
            relative += gamma(weight.shape[1] + 1, U32)
        elif isinstance(layer, nn.ReLU):
            value = value.clamp_min(0.0)
        elif not isinstance(layer, nn.Identity):
            raise TypeError(f"no error bound for {type(layer).__name__}")
    return value.numpy(), relative * magnitude.numpy()


def float32_normalize_error(values: np.ndarray, errors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Value and float32 error bound of ``x / ||x||`` over the last axis, for an input with error at most ``errors``.

    Propagated: ``||x / ||x|| - x' / ||x'|| || <= 2 ||x - x'|| / ||x||``, and ``||x|| >= ||v|| - ||e||``. Own rounding:
    the norm of d terms has relative error at most ``gamma_{d/2 + 1}`` (sum of squares, then the square root), the
    division one more u: at most ``gamma_{d + 2} |y_i|`` per element.

    :param values: x, shape (..., d)
    :param errors: Bound on the error of x, same shape
    :return: ``(values, errors)`` of the normalised vectors
    """
    norm = np.linalg.norm(values, axis=-1, keepdims=True)
    error_norm = np.linalg.norm(errors, axis=-1, keepdims=True)
    assert (norm > error_norm).all(), "the error bound does not separate x from zero"
    normalized = values / norm
    return normalized, 2 * error_norm / (norm - error_norm) + gamma(values.shape[-1] + 2, U32) * np.abs(normalized)


def posterior_error(
    features: np.ndarray,
    feature_errors: np.ndarray,
    targets: np.ndarray,
    prior_variance: float,
    noise_variance: float,
    weights: np.ndarray | None = None,
    target_errors: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    The BLR posterior ``P = I / s_p^2 + Phi^T W Phi / s_n^2``, ``mu = P^-1 Phi^T W y / s_n^2`` (W = diag(weights))
    from ``features`` in float64, and componentwise bounds on how far an implementation's ``L L^T`` (its Cholesky
    factor of P) and mu may lie from them, when the features it saw differ from ``features`` by at most
    ``feature_errors`` and it accumulates and factorises in float64.

    - Features and targets: ``|Phi'^T W Phi' - Phi^T W Phi| <= 2 |Phi|^T W D + D^T W D`` (D the feature error
      bound), and ``|Phi'^T W y' - Phi^T W y| <= D^T W |y| + (|Phi| + D)^T W E`` (E the target error bound).
    - Accumulating n rows in float64 (either side: implementation or reference): ``gamma_n`` times the magnitudes
      ``|Phi|^T W |Phi|`` and ``|Phi|^T W |y|``, for each of the two.
    - Cholesky and its triangular solves (Higham Thm 10.3, 10.4): backward error ``gamma_{3d + 1} |L| |L^T|``, on each
      side; as a matrix product ``L L^T`` itself adds ``gamma_d |L| |L^T|``.
    - Mean: first-order perturbation of ``P mu = b``: ``|d mu| <= |P^-1| (|dP| |mu| + |db|)``, doubled to cover the
      second-order terms (the feature errors here are below 1e-5 relative, their square negligible).

    :param features: Phi, shape (n, d), float64
    :param feature_errors: D, bound on the error of the features the implementation saw, shape (n, d)
    :param targets: y, shape (n,)
    :param prior_variance: s_p^2
    :param noise_variance: s_n^2
    :param weights: Per-row weights (forgetting), default 1
    :param target_errors: E, bound on the error of the targets the implementation saw, shape (n,); default 0
    :return: ``(precision, mean, precision_error, mean_error)``: P, mu and the bounds on ``|L L^T - P|`` and
        ``|mu' - mu|``
    """
    n, d = features.shape
    w = np.ones(n) if weights is None else weights
    weighted = features * w[:, None]
    precision = np.eye(d) / prior_variance + weighted.T @ features / noise_variance
    rhs = weighted.T @ targets / noise_variance
    magnitude = np.abs(weighted).T @ np.abs(features)
    precision_error = (
        2 * np.abs(weighted).T @ feature_errors
        + (feature_errors * w[:, None]).T @ feature_errors
        + 2 * gamma(n, U64) * magnitude
    ) / noise_variance
    rhs_error = (
        (feature_errors * w[:, None]).T @ np.abs(targets) + 2 * gamma(n, U64) * np.abs(weighted).T @ np.abs(targets)
    ) / noise_variance
    if target_errors is not None:
        rhs_error += ((np.abs(features) + feature_errors) * w[:, None]).T @ target_errors / noise_variance
    # the factor's own backward error, on both sides, from |L| |L^T| of the exact factor (the computed one is within u of it)
    chol = np.linalg.cholesky(precision)
    factor_error = 2 * gamma(3 * d + 1, U64) * np.abs(chol) @ np.abs(chol).T
    mean = np.linalg.solve(precision, rhs)
    covariance = np.linalg.inv(precision)
    mean_error = 2 * np.abs(covariance) @ ((precision_error + factor_error) @ np.abs(mean) + rhs_error)
    return precision, mean, precision_error + factor_error + gamma(d, U64) * np.abs(chol) @ np.abs(chol).T, mean_error


def float32_network_error(network: nn.Module, inputs: th.Tensor, head_fan_ins: Iterable[int] = ()) -> np.ndarray:
    """
    A bound on the float32 rounding error of ``network(inputs)``, for networks of linear maps (``Linear``, ``Conv2d``,
    a final product with a weight matrix such as a BLR head) and ReLUs, as :func:`float32_mlp_error` derives it:
    ``(sum over the linear maps of gamma_{fan-in + 1}) * m``, with ``m`` the output of the same network with every
    weight, bias and input replaced by its absolute value (through ReLUs of non-negative inputs that network is
    linear, so it computes the magnitudes ``|W| m_prev + |b|`` layer by layer). One more u for the image scaling (a
    division by 255).

    :param network: The network, e.g. a policy's ``q_net``
    :param inputs: Observations as the network takes them
    :param head_fan_ins: Fan-ins of linear maps that are not modules (e.g. ``W^T phi`` of a BLR head: d)
    :return: float64 array of the output's shape
    """
    magnitude_network = copy.deepcopy(network)
    with th.no_grad():
        for tensor in [*magnitude_network.parameters(), *magnitude_network.buffers()]:
            if tensor.is_floating_point():
                tensor.abs_()
        magnitude = magnitude_network(inputs.abs() if inputs.is_floating_point() else inputs).double()
    fan_ins = list(head_fan_ins)
    for module in network.modules():
        if isinstance(module, nn.Linear):
            fan_ins.append(module.in_features)
        elif isinstance(module, nn.Conv2d):
            fan_ins.append(module.in_channels // module.groups * math.prod(module.kernel_size))
        elif len(list(module.children())) == 0 and any(True for _ in module.parameters(recurse=False)):
            raise TypeError(f"no error bound for {type(module).__name__}")
    relative = U32 + sum(gamma(n + 1, U32) for n in fan_ins)
    # m itself is evaluated like the network (SB3 casts observations to float32): a sum of non-negative terms, it
    # comes out at least (1 - relative) times the exact magnitude
    return relative / (1 - relative) * magnitude.numpy()
