"""Optuna samplers and converters for BDQN and SU, in the format of ``rl_zoo3/hyperparams_opt.py`` (rl-zoo3 2.9).

In the zoo a *sampler* ``(trial, n_actions, n_envs, additional_args) -> hyperparams`` draws the raw values with
``trial.suggest_*`` and returns them already converted to constructor arguments; the *converter*
``(trial.params) -> hyperparams`` does the same conversion from a stored trial (``--trial-id``).
:func:`sb3_bdqn.zoo.register_algos` registers them in ``HYPERPARAMS_SAMPLER`` / ``HYPERPARAMS_CONVERTER``.
Nothing here imports rl_zoo3 or optuna at import time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import torch as th

if TYPE_CHECKING:  # pragma: no cover
    import optuna

#: Same names and sizes as the zoo's off-policy converter (``convert_offpolicy_params``).
#: For BDQN the last entry is the dimension ``d`` of the Bayesian linear regression.
NET_ARCHS: dict[str, list[int]] = {
    "tiny": [64],
    "small": [64, 64],
    "medium": [256, 256],
    "big": [400, 300],
}

#: ``"paper"`` keeps BDQN's default optimiser (centered RMSProp of the paper); ``"adam"`` is SB3's usual default.
OPTIMIZERS: dict[str, type[th.optim.Optimizer] | None] = {
    "paper": None,
    "adam": th.optim.Adam,
}


def convert_bdqn_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """
    Convert raw Optuna values (``trial.params``) to BDQN constructor arguments.

    :param sampled_params: the values drawn by :func:`sample_bdqn_params`
    :return: keyword arguments for ``BDQN`` (``policy_kwargs`` as a dict)
    """
    params = dict(sampled_params)
    hyperparams: dict[str, Any] = {}
    hyperparams["gamma"] = 1.0 - params.pop("one_minus_gamma")
    hyperparams["batch_size"] = 2 ** params.pop("batch_size_pow")
    train_freq = params.pop("train_freq")
    subsample_steps = params.pop("subsample_steps", 1)
    hyperparams["train_freq"] = train_freq
    hyperparams["gradient_steps"] = max(train_freq // subsample_steps, 1)

    policy_kwargs: dict[str, Any] = {"net_arch": NET_ARCHS[params.pop("net_arch")]}
    optimizer_class = OPTIMIZERS[params.pop("optimizer", "paper")]
    if optimizer_class is not None:
        policy_kwargs["optimizer_class"] = optimizer_class
    hyperparams["policy_kwargs"] = policy_kwargs

    # A learned noise variance starts from the sampled value (``"auto_<initial value>"``, as SAC's ``ent_coef``)
    if params.pop("learn_noise_variance", False):
        params["noise_variance"] = f"auto_{params['noise_variance']}"
    # Everything else is a BDQN argument under its own name
    # (learning_rate, target_update_interval, sample_interval, posterior_update_interval,
    # posterior_batch_size, prior_variance, noise_variance, covariance_scale, ...)
    hyperparams.update(params)
    return hyperparams


def sample_bdqn_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Sampler for BDQN hyperparameters: the BDQN-specific periods and variances plus learning rate,
    batch size, network size and optimiser.

    :param trial: Optuna trial
    :param n_actions: unused (continuous-action noise in the zoo)
    :param n_envs: number of environments
    :param additional_args: zoo extras (HER flags), unused
    :return: BDQN constructor arguments
    """
    one_minus_gamma = trial.suggest_float("one_minus_gamma", 0.0001, 0.03, log=True)
    # 2**5 = 32 ... 2**8 = 256
    batch_size_pow = trial.suggest_int("batch_size_pow", 5, 8)
    trial.suggest_float("learning_rate", 1e-5, 5e-3, log=True)
    trial.suggest_categorical("optimizer", list(OPTIMIZERS))
    train_freq = trial.suggest_int("train_freq", 1, 8)
    trial.suggest_int("subsample_steps", 1, min(train_freq, 4))
    trial.suggest_categorical("net_arch", list(NET_ARCHS))
    # Periods (in environment steps)
    trial.suggest_int("target_update_interval", 10, 20_000, log=True)
    trial.suggest_int("sample_interval", 10, 10_000, log=True)
    trial.suggest_int("posterior_update_interval", 500, 100_000, log=True)
    trial.suggest_int("posterior_batch_size", 500, 100_000, log=True)
    # Bayesian linear regression
    trial.suggest_float("prior_variance", 1e-4, 10.0, log=True)
    trial.suggest_float("noise_variance", 1e-2, 10.0, log=True)
    trial.suggest_categorical("learn_noise_variance", [False, True])
    trial.suggest_float("covariance_scale", 1e-3, 1.0, log=True)

    trial.set_user_attr("gamma", 1 - one_minus_gamma)
    trial.set_user_attr("batch_size", 2**batch_size_pow)
    # the same conversion as for a stored trial (--trial-id)
    return convert_bdqn_params(trial.params)


#: SU's torso: hidden layers after the features extractor (``[]``: phi and psi read the extractor's output, as in the
#: authors' tabular code on one-hot states).
SU_NET_ARCHS: dict[str, list[int]] = {
    "none": [],
    "tiny": [64],
    "small": [64, 64],
    "medium": [256, 256],
}

#: Initial weight of SU's psi layer: ``"one"`` = the authors' tabular constant 1 (suits one-hot states),
#: ``"default"`` = torch's initialisation (SU's ``CnnPolicy`` default).
SU_PSI_INITS: dict[str, float | None] = {"default": None, "one": 1.0}

#: SU's ``normalize_reward_features``: none (the authors' tabular code), each phi(s, a) to unit norm (SU's presets
#: with a learned torso), or phi(s, .) over all actions jointly (the authors' Atari code).
SU_REWARD_FEATURE_NORMS: dict[str, bool | str] = {"none": False, "per_action": True, "joint": "joint"}

#: When SU redraws an environment's Thompson noise: at its episode end (the authors' tabular code), every
#: ``sample_interval`` steps (their Atari code), or both.
SU_RESAMPLING: tuple[str, ...] = ("episode", "interval", "both")

#: Gradient-norm clipping: none (the authors' tabular code) or 10 (their Atari code).
SU_MAX_GRAD_NORMS: dict[str, float | None] = {"none": None, "10": 10.0}


def convert_su_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """
    Convert raw Optuna values (``trial.params``) to SU constructor arguments.

    :param sampled_params: the values drawn by :func:`sample_su_params`
    :return: keyword arguments for ``SU`` (``policy_kwargs`` as a dict)
    """
    params = dict(sampled_params)
    hyperparams: dict[str, Any] = {}
    hyperparams["gamma"] = 1.0 - params.pop("one_minus_gamma")
    hyperparams["batch_size"] = 2 ** params.pop("batch_size_pow")
    # Gradient steps per environment step = 2 ** replay_ratio_pow (1/4 in the authors' Atari code, 4 in their
    # tabular Deep Sea code: 40 per episode of 10 steps); counted in steps, so that any number of envs works
    train_freq = params.pop("train_freq")
    hyperparams["train_freq"] = train_freq
    hyperparams["gradient_steps"] = max(round(train_freq * 2.0 ** params.pop("replay_ratio_pow")), 1)
    hyperparams["policy_kwargs"] = {
        "net_arch": SU_NET_ARCHS[params.pop("net_arch")],
        "reward_features_dim": params.pop("reward_features_dim"),
        "psi_init": SU_PSI_INITS[params.pop("psi_init")],
        "normalize_reward_features": SU_REWARD_FEATURE_NORMS[params.pop("normalize_reward_features")],
        "shared_successor_features": params.pop("shared_successor_features"),
    }
    resampling = params.pop("resampling")
    sample_interval = params.pop("sample_interval", None)
    hyperparams["resample_on_episode_end"] = resampling in ("episode", "both")
    hyperparams["sample_interval"] = None if resampling == "episode" else sample_interval
    hyperparams["max_grad_norm"] = SU_MAX_GRAD_NORMS[params.pop("max_grad_norm")]
    # Everything else is an SU argument under its own name
    # (learning_rate, target_update_interval, n_policy_samples, prior_variance, noise_variance, policy_noise_scale,
    # posterior_decay, reward_loss, detach_reward_features)
    hyperparams.update(params)
    return hyperparams


def sample_su_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    Sampler for SU hyperparameters: the BLR variances, the Thompson schedule, the number of draws for ``pi_hat``,
    the size d of phi / psi / w, the torso, plus learning rate, batch size, gradient-step ratio and target period.
    The ranges span the authors' tabular and Atari settings. ``covariance_scale`` is not sampled: scaling both
    variances by c scales ``Sigma`` by c, so it adds nothing to them.

    :param trial: Optuna trial
    :param n_actions: unused (continuous-action noise in the zoo)
    :param n_envs: number of environments
    :param additional_args: zoo extras (HER flags), unused
    :return: SU constructor arguments
    """
    one_minus_gamma = trial.suggest_float("one_minus_gamma", 0.0001, 0.03, log=True)
    # 2**5 = 32 (Atari code) ... 2**8 = 256 (tabular code: 100)
    batch_size_pow = trial.suggest_int("batch_size_pow", 5, 8)
    # Adam: 5e-5 (Atari code) ... 1e-3 (tabular code)
    trial.suggest_float("learning_rate", 1e-5, 5e-3, log=True)
    trial.suggest_int("train_freq", 1, 8)
    # 1/4 ... 4 gradient steps per environment step
    trial.suggest_int("replay_ratio_pow", -2, 2)
    trial.suggest_categorical("net_arch", list(SU_NET_ARCHS))
    # d: 20 (tabular Deep Sea), 64 (Atari)
    trial.suggest_categorical("reward_features_dim", [16, 32, 64, 128])
    trial.suggest_categorical("psi_init", list(SU_PSI_INITS))
    trial.suggest_categorical("normalize_reward_features", list(SU_REWARD_FEATURE_NORMS))
    # psi with a part shared by all actions: the authors' Atari head (True), their tabular head (False)
    trial.suggest_categorical("shared_successor_features", [True, False])
    # 1 (tabular: no target network) ... 10k (Atari), in environment steps
    trial.suggest_int("target_update_interval", 1, 20_000, log=True)
    resampling = trial.suggest_categorical("resampling", list(SU_RESAMPLING))
    if resampling != "episode":
        # 250 in the Atari code
        trial.suggest_int("sample_interval", 10, 10_000, log=True)
    # K draws for pi_hat: 20 (tabular) ... 100 (Atari)
    trial.suggest_int("n_policy_samples", 10, 200, log=True)
    trial.suggest_categorical("max_grad_norm", list(SU_MAX_GRAD_NORMS))
    # BLR variances: 1e-6 (Atari beta^2) ... 1 (tabular Deep Sea prior and noise)
    trial.suggest_float("prior_variance", 1e-6, 10.0, log=True)
    trial.suggest_float("noise_variance", 1e-6, 10.0, log=True)
    # beta on the std of the pi_hat draws: 1e-3 (tabular tree spec) ... 1e-2 (tabular Deep Sea spec) ... 1 (acting spread)
    trial.suggest_float("policy_noise_scale", 1e-4, 1.0, log=True)
    # BLR forgetting per observation: none (tabular code), 1e-5 (Atari code), up to a window of ~1,000 observations
    trial.suggest_categorical("posterior_decay", [0.0, 1e-5, 1e-4, 1e-3])
    # the tabular code's reward MSE and detached phi in the psi target, or the Atari code's Huber and phi trained by it
    trial.suggest_categorical("reward_loss", ["mse", "huber"])
    trial.suggest_categorical("detach_reward_features", [True, False])

    trial.set_user_attr("gamma", 1 - one_minus_gamma)
    trial.set_user_attr("batch_size", 2**batch_size_pow)
    # the same conversion as for a stored trial (--trial-id)
    return convert_su_params(trial.params)
