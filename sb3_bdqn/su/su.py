"""
Successor Uncertainties (SU): Janz, Hron, Mazur, Hofmann, Hernandez-Lobato & Tschiatschek, "Successor Uncertainties:
Exploration and Uncertainty in Temporal Difference Learning", NeurIPS 2019 (https://arxiv.org/abs/1810.06530).
"""

import copy
import warnings
from typing import Any, ClassVar, Literal, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import NStepReplayBuffer, ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.torch_layers import NatureCNN
from stable_baselines3.common.type_aliases import (
    GymEnv,
    MaybeCallback,
    ReplayBufferSamples,
    RolloutReturn,
    Schedule,
    TrainFreq,
    TrainFrequencyUnit,
)
from stable_baselines3.common.utils import get_parameters_by_name, polyak_update
from stable_baselines3.common.vec_env import VecEnv
from torch.nn import functional as F

from sb3_bdqn.common import blr
from sb3_bdqn.common.callbacks import crossed_multiple, install_callbacks
from sb3_bdqn.common.diagnostics import DisagreementCounter
from sb3_bdqn.common.numerics import flushed_denormals
from sb3_bdqn.common.save_util import CheckedLoadMixin
from sb3_bdqn.common.validation import check_float, check_int, check_off_policy_arguments
from sb3_bdqn.su.policies import CnnPolicy, MlpPolicy, MultiInputPolicy, SUNetwork, SUPolicy, SUQNetwork, near_maxima

SelfSU = TypeVar("SelfSU", bound="SU")

#: Heads that ``SU`` gives its own policies (``MlpPolicy``, ``CnnPolicy``, ``MultiInputPolicy``) under the user's
#: ``policy_kwargs``: ``phi = ReLU(Linear(torso, d * n_actions))`` with each ``phi(s, a)`` scaled to unit norm,
#: ``d = 64`` (the authors' Atari head size), psi with torch's initialisation. Plus DQN's torso: an MLP 64-64 after the
#: features extractor, none after the Nature CNN.
DEFAULT_POLICY_KWARGS: dict[str, Any] = dict(
    phi_net_arch=[], reward_features_dim=64, psi_init=None, normalize_reward_features=True
)

#: The authors' tabular Deep Sea settings (github.com/DavidJanz/successor_uncertainties_tabular,
#: ``specs/deepsea_su.json`` and the code it runs) as SU arguments, except the replay (every transition kept):
#: ``SU("MlpPolicy", env, **copy.deepcopy(SU_DEEP_SEA_KWARGS))``. The zoo's ``DeepSea-v0`` preset
#: (``hyperparams/su.yml``) holds the same values.
SU_DEEP_SEA_KWARGS: dict[str, Any] = dict(
    # phi = one-hot -> ReLU(d) -> ReLU(d |A|) with |Xavier| weights, psi linear from the one-hot state with weights 1,
    # w zero
    policy_kwargs=dict(
        net_arch=[],
        phi_net_arch=[20],
        reward_features_dim=20,
        psi_init=1.0,
        normalize_reward_features=False,
        reward_weights_init="zero",
    ),
    learning_rate=1e-3,
    buffer_size=1_000_000,
    learning_starts=0,
    batch_size=100,
    tau=1.0,
    gamma=1.0,
    train_freq=(1, "episode"),
    gradient_steps=40,
    target_update_interval=1,
    sample_interval=None,
    resample_on_episode_end=True,
    prior_variance=1.0,
    noise_variance=1.0,
    covariance_scale=1.0,
    n_policy_samples=20,
    policy_noise_scale=0.01,
    posterior_decay=0.0,
    policy_draws="independent",
    reward_loss="mse",
    detach_reward_features=True,
    max_grad_norm=None,
)

#: ``SU_DEEP_SEA_KWARGS`` with ``pi_hat`` estimated from joint draws of w, so that it does not turn greedy on the noise
#: in w, at a tenth of the acting spread, so that psi does not average over both branches wherever the draws are
#: undecided (which weighs a cell k steps ahead by 2^-k), and a phi head without biases, so that fitting the noisy
#: rewards of visited states does not switch off the features of unvisited ones: the configuration of the
#: stochastic Deep Sea results, chosen on tuning seeds (docs: results, Deep Sea).
SU_STOCHASTIC_DEEP_SEA_KWARGS: dict[str, Any] = {
    **copy.deepcopy(SU_DEEP_SEA_KWARGS),
    "policy_draws": "joint",
    "policy_noise_scale": 0.1,
}
SU_STOCHASTIC_DEEP_SEA_KWARGS["policy_kwargs"]["reward_features_bias"] = False


def thompson_probabilities(q_values: th.Tensor, q_stds: th.Tensor, n_samples: int) -> th.Tensor:
    """
    Monte-Carlo estimate of ``pi_hat(a | s)``, the probability that a is the argmax of a sampled Q-function, from
    independent normal draws ``Q~(s, a) ~ N(q_values, q_stds^2)`` per action. Independent marginals, not joint draws
    of w, as in both of the authors' code bases. A draw with tied maxima counts ``1 / #ties`` for each of them: the
    expectation of the authors' random tie-break, without its variance or its random numbers.

    :param q_values: Means ``psi(s, a)^T w``, shape (N, |A|)
    :param q_stds: Spreads of the draws, shape (N, |A|)
    :param n_samples: Number K of draws
    :return: Probabilities, shape (N, |A|)
    """
    draws = q_values + q_stds * th.randn(n_samples, *q_values.shape, dtype=q_values.dtype, device=q_values.device)
    maxima = near_maxima(draws).to(q_values.dtype)
    return (maxima / maxima.sum(dim=-1, keepdim=True)).mean(dim=0)


def joint_thompson_probabilities(successor_features: th.Tensor, weight_draws: th.Tensor) -> th.Tensor:
    """
    Monte-Carlo estimate of ``pi_hat(a | s)`` from joint draws of w: each draw ``w~_k`` gives the whole Q-function
    ``psi(s, .)^T w~_k``, so the actions' values keep the correlation their shared w gives them (the spread of a
    difference ``Q(s, a) - Q(s, b)`` is ``sqrt(dpsi^T Sigma dpsi)``, not that of independent marginals). Ties count
    ``1 / #ties`` for each of them.

    :param successor_features: psi(s, a), shape (N, |A|, d)
    :param weight_draws: ``w~_k``, shape (K, d)
    :return: Probabilities, shape (N, |A|)
    """
    draws = th.einsum("nad,kd->kna", successor_features, weight_draws.to(successor_features.dtype))
    maxima = near_maxima(draws).to(draws.dtype)
    return (maxima / maxima.sum(dim=-1, keepdim=True)).mean(dim=0)


def expected_sarsa_targets(
    reward_features: th.Tensor,
    rewards: th.Tensor,
    next_successor_features: th.Tensor,
    next_probabilities: th.Tensor,
    next_weights: th.Tensor,
    dones: th.Tensor,
    gamma: float,
) -> tuple[th.Tensor, th.Tensor]:
    """
    The TD targets of SU, following the Thompson policy at s' (expected SARSA), not the greedy one.

    ``psi_bar = sum_a' pi_hat(a' | s') psi(s', a')``; successor features ``phi(s, a) + gamma (1 - d) psi_bar``;
    Q-values ``r + gamma (1 - d) psi_bar^T w``.

    :param reward_features: phi(s, a) of the taken actions, shape (N, d)
    :param rewards: r, shape (N, 1)
    :param next_successor_features: psi(s', a'), shape (N, |A|, d)
    :param next_probabilities: pi_hat(a' | s'), shape (N, |A|)
    :param next_weights: w used for the Q target, shape (d,)
    :param dones: 1 where s' is terminal, shape (N, 1)
    :param gamma: Discount factor
    :return: ``(successor_targets, q_targets)``, shapes (N, d) and (N, 1)
    """
    expected_next = (next_probabilities.unsqueeze(-1) * next_successor_features).sum(dim=1)
    bootstrap = gamma * (1 - dones)
    return reward_features + bootstrap * expected_next, rewards + bootstrap * (expected_next @ next_weights).unsqueeze(-1)


def _check_options(
    detach_reward_features: bool,
    policy_draws: str,
    n_steps: int,
    replay_buffer_class: type[ReplayBuffer] | None,
) -> None:
    """Refuse SU's flags and choices outside their accepted values, naming the parameter."""
    if not isinstance(detach_reward_features, bool):
        raise ValueError(f"detach_reward_features must be True or False, got {detach_reward_features!r}")
    if policy_draws not in ("independent", "joint"):
        raise ValueError(f"policy_draws must be 'independent' or 'joint', got {policy_draws!r}")
    if isinstance(n_steps, bool) or not isinstance(n_steps, int | np.integer) or n_steps != 1:
        raise ValueError(
            f"n_steps must be 1, got {n_steps!r}: SU's successor-feature target needs phi(s_k, a_k) at every step "
            "of an n-step return, which n-step replay does not keep"
        )
    if replay_buffer_class is not None and issubclass(replay_buffer_class, NStepReplayBuffer):
        raise ValueError(
            f"replay_buffer_class must not be an n-step buffer, got {replay_buffer_class.__name__}: SU's "
            "successor-feature target needs phi(s_k, a_k) at every step of an n-step return, which it does not keep"
        )


class SU(CheckedLoadMixin, OffPolicyAlgorithm):
    """
    Successor Uncertainties (SU): Thompson sampling of a Q-function ``psi(s, a)^T w~`` built from successor features
    psi and one reward-weight vector w with a Bayesian linear regression (BLR) posterior.
    Paper: Janz et al., NeurIPS 2019 (https://arxiv.org/abs/1810.06530); code: github.com/DavidJanz/
    successor_uncertainties_tabular and .../successor_uncertainties_atari.

    Model (see :class:`~sb3_bdqn.su.policies.SUNetwork`): reward features ``phi(s, a)`` with ``r ~ phi^T w``, successor
    features ``psi(s, a) ~ E[sum_t gamma^t phi(s_t, a_t)]`` and ``Q = psi^T w``. The BLR of observed rewards on phi
    (prior ``N(0, prior_variance I)``, noise ``noise_variance``, float64, updated at every environment step with phi
    as computed when acting) gives ``Sigma``; as in both of the authors' code bases, the mean of the draws is the
    SGD-trained w and the BLR supplies ``Sigma`` only: ``w~_i = w + eps_i``, ``eps_i ~ N(0, Sigma)``, one draw per
    environment, redrawn when its episode ends (and/or every ``sample_interval`` steps). Losses, one optimizer step
    on their sum: ``MSE(phi^T w, r)`` (or Huber: ``reward_loss``);
    ``Huber(psi(s, a), phi(s, a) + gamma (1 - d) sum_a' pi_hat(a'|s') psi_tgt(s', a'))``;
    ``Huber(psi^T w, r + gamma (1 - d) (sum_a' pi_hat psi_tgt)^T w_tgt)``, where ``pi_hat(a'|s')`` is the probability that
    a' is greedy under a draw of Q, estimated as in both of the authors' code bases from ``n_policy_samples`` draws of
    independent normals per action, ``N(psi^T w, policy_noise_scale^2 psi^T Sigma psi)`` (so psi follows the
    exploration policy, as the paper requires, with the spread the authors' Deep Sea spec gives it).

    The defaults suit any Discrete task, with one or several environments, time limits included: SB3 DQN's schedule
    (4 environment steps per gradient step of batch 32, 100 warm-up steps, ``gamma`` 0.99, gradient clipping at 10),
    a target period of 1,000 steps, the authors' BLR settings (unit variances, one draw per episode, 20 draws for
    ``pi_hat`` with ``policy_noise_scale`` 0.01) and, for SU's own policies, the heads of ``DEFAULT_POLICY_KWARGS``.
    The authors' tabular Deep Sea settings are one argument set away: ``SU_DEEP_SEA_KWARGS`` (the zoo's
    ``DeepSea-v0`` preset).

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, ...)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: The learning rate, it can be a function of the current progress remaining (from 1 to 0).
        Adam 1e-3 as in the authors' tabular code.
    :param buffer_size: size of the replay buffer (1,000,000 as SB3's DQN; the authors' tabular code keeps the last
        10,000 transitions, which loses the deep Deep Sea transitions from N = 36 on)
    :param learning_starts: how many steps of the model to collect transitions for before learning starts (100 as
        SB3's DQN; before ``learning_starts`` SB3 acts uniformly at random. 0 in the authors' tabular code, which acts
        by Thompson sampling and trains from the first episode)
    :param batch_size: Minibatch size for each gradient update (32 as SB3's DQN and the authors' Atari code; 100 in
        their tabular code)
    :param tau: the soft update coefficient ("Polyak update", between 0 and 1) default 1 for hard update
    :param gamma: the discount factor (0.99 as SB3's DQN and the authors' Atari code; 1 in their tabular Deep Sea
        runs, which have no time limit: with SB3's bootstrapping at time limits, psi has no fixed point at 1)
    :param train_freq: Update the model every ``train_freq`` steps (4 as SB3's DQN and the authors' Atari code).
        Alternatively pass a tuple of frequency and unit like ``(5, "step")`` or ``(2, "episode")``; ``(1, "episode")``
        in the authors' tabular code. With several environments an episode unit counts the episodes of all of them:
        ``(1, "episode")`` trains after each episode that any environment finishes.
    :param gradient_steps: How many gradient steps to do after each rollout (1 as SB3's DQN; 40 per episode in the
        authors' tabular code). ``-1`` means as many gradient steps as steps done in the environment during the rollout.
    :param replay_buffer_class: Replay buffer class to use (for instance ``HerReplayBuffer``).
        If ``None``, it will be automatically selected.
    :param replay_buffer_kwargs: Keyword arguments to pass to the replay buffer on creation.
    :param optimize_memory_usage: Enable a memory efficient variant of the replay buffer
        at a cost of more complexity.
    :param n_steps: n-step returns are not supported: only 1 is accepted (SU's successor-feature target would need
        ``phi(s_k, a_k)`` at every step of the return, which n-step replay does not keep), and n-step replay buffer
        classes are refused
    :param target_update_interval: update the target network every ``target_update_interval`` environment steps
        (1,000 by default; 10,000 in the authors' Atari code; their tabular code has no target network, for which a
        sync at every step, 1, is the closest: the target then only stays fixed during one rollout's gradient steps)
    :param sample_interval: also redraw every environment's Thompson noise every ``sample_interval`` environment
        steps (None, the default: never; the authors' Atari code uses 250, without episode-end draws)
    :param resample_on_episode_end: redraw an environment's Thompson noise when its episode ends (the authors'
        tabular code: one draw per episode)
    :param prior_variance: prior variance of every component of w (1 in the authors' Deep Sea spec, ``prior``)
    :param noise_variance: noise variance of the rewards in the BLR (1 in the authors' tabular code: its rank-one
        update of ``Sigma`` divides by ``1 + phi^T Sigma phi``)
    :param covariance_scale: factor on ``Sigma`` when drawing (1 in the paper); 0 acts greedily on ``psi^T w``
    :param n_policy_samples: number K of draws estimating ``pi_hat`` in the TD targets (20 in the authors' tabular
        code, 100 in their Atari code)
    :param policy_noise_scale: beta, the factor on the posterior std ``sqrt(psi^T Sigma psi)`` of each ``Q(s', a')``
        in the draws that estimate ``pi_hat`` (``policy_arg``: 0.01 in the authors' Deep Sea spec, 0.001 in their tree
        spec); 1 would follow the acting draws' spread, 0 makes ``pi_hat`` greedy on ``psi^T w`` (ties split evenly)
    :param posterior_decay: forgetting of the BLR statistics: before each observation, the earlier ones are weighted by
        ``1 - posterior_decay`` (0, the default: none, as the authors' tabular code; 1e-5 per sample in their Atari
        code), so ``Sigma`` reflects about the last ``1 / posterior_decay`` observations instead of shrinking for ever
        (the prior stays ``N(0, prior_variance I)``). The rewards of the ``learning_starts`` warm-up are observed too.
    :param policy_draws: how ``pi_hat`` is estimated: ``"independent"`` normals per action with each Q's own posterior
        std (both of the authors' code bases, the default), which ignore that the actions' values share w, or
        ``"joint"`` draws ``w~ ~ N(w, policy_noise_scale^2 Sigma)``, each giving a whole Q-function, so that
        with ``policy_noise_scale`` equal to ``covariance_scale ** 0.5`` pi_hat is the acting policy's probability of
        each action (up to the target network's w in place of the online one)
    :param reward_loss: loss of the reward regression ``phi^T w ~ r``: ``"mse"`` (the authors' tabular code) or
        ``"huber"`` (their Atari code)
    :param detach_reward_features: phi(s, a) enters the successor-feature target detached (True, the authors' tabular
        code), or with its gradient, so that the successor-feature loss trains phi too (False, their Atari code)
    :param max_grad_norm: The maximum value for the gradient clipping (10, as SB3's DQN and the authors' Atari code;
        None: no clipping, as their tabular code)
    :param stats_window_size: Window size for the rollout logging, specifying the number of episodes to average
        the reported success rate, mean episode length, and mean reward over
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation (``net_arch``, ``phi_net_arch``,
        ``reward_features_dim``, ``psi_init``, ``normalize_reward_features``: see
        :class:`~sb3_bdqn.su.policies.SUPolicy`). For SU's own policies, the arguments of ``DEFAULT_POLICY_KWARGS``
        and DQN's torso (``net_arch=[64, 64]``, or ``[]`` after the Nature CNN) fill in what is not given; the
        resolved arguments are the ones saved with the model.
    :param verbose: the verbosity level: 0 no output, 1 info, 2 debug
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run.
        Setting it to auto, the code will be run on the GPU if possible.
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }
    # The BLR mean of w, which older files lack (recomputed at the next draw)
    buffers_added_since: ClassVar[tuple[tuple[str, str], ...]] = (("policy", "posterior.posterior_mean"),)
    # Options of earlier versions (what they now always do) and their state, which files saved by them hold
    retired_settings: ClassVar[dict[str, Any]] = {
        "q_bootstrap": "expected_sarsa",
        "decay_prior": False,
        "observe_warmup": True,
        "bootstrap_weights": "target",
        "thompson_mean": "weights",
        "refit_posterior": False,
        "prior_weight": None,
        "_warmup_step": None,
    }
    # Every n-th acting step also computes the mean-greedy actions, to log rollout/thompson_disagreement (as BDQN)
    disagreement_every: int = 8
    su_net: SUNetwork
    su_net_target: SUNetwork
    q_net: SUQNetwork
    q_net_target: SUQNetwork
    policy: SUPolicy

    def __init__(
        self,
        policy: str | type[SUPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 32,
        tau: float = 1.0,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        target_update_interval: int = 1_000,
        sample_interval: int | None = None,
        resample_on_episode_end: bool = True,
        prior_variance: float = 1.0,
        noise_variance: float = 1.0,
        covariance_scale: float = 1.0,
        n_policy_samples: int = 20,
        policy_noise_scale: float = 0.01,
        posterior_decay: float = 0.0,
        policy_draws: Literal["independent", "joint"] = "independent",
        reward_loss: str = "mse",
        detach_reward_features: bool = True,
        max_grad_norm: float | None = 10,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        check_off_policy_arguments(locals())
        check_int("n_policy_samples", n_policy_samples)
        if sample_interval is not None:
            check_int("sample_interval", sample_interval)
        if sample_interval is None and not resample_on_episode_end:
            raise ValueError(
                "the Thompson draw would never change: set resample_on_episode_end=True or sample_interval to a positive "
                "integer (got sample_interval=None and resample_on_episode_end=False)"
            )
        check_float("prior_variance", prior_variance, low=0.0, low_open=True)
        check_float("noise_variance", noise_variance, low=0.0, low_open=True)
        check_float("covariance_scale", covariance_scale, low=0.0)
        check_float("policy_noise_scale", policy_noise_scale, low=0.0)
        check_float("posterior_decay", posterior_decay, low=0.0, high=1.0, high_open=True)
        if reward_loss not in ("mse", "huber"):
            raise ValueError(f"reward_loss must be 'mse' or 'huber', got {reward_loss!r}")
        _check_options(
            detach_reward_features=detach_reward_features,
            policy_draws=policy_draws,
            n_steps=n_steps,
            replay_buffer_class=replay_buffer_class,
        )

        policy_kwargs = self._default_policy_kwargs(policy, policy_kwargs)
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=None,  # Thompson sampling explores
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.Discrete,),
            support_multi_env=True,
        )

        self.target_update_interval = target_update_interval
        self.sample_interval = sample_interval
        self.resample_on_episode_end = resample_on_episode_end
        self.prior_variance = prior_variance
        self.noise_variance = noise_variance
        self.covariance_scale = covariance_scale
        self.n_policy_samples = n_policy_samples
        self.policy_noise_scale = policy_noise_scale
        self.posterior_decay = posterior_decay
        self.policy_draws = policy_draws
        self.reward_loss = reward_loss
        self.detach_reward_features = detach_reward_features
        self.max_grad_norm = max_grad_norm
        # For updating the target network with multiple envs:
        self._n_calls = 0
        # Schedule counter, pickled with the model: Thompson draws made, one per environment redrawn
        self.n_thompson_resamples = 0
        self.n_posterior_failures = 0
        self._disagreement = DisagreementCounter()
        self._n_action_calls = 0
        # phi(s, a) of the actions just taken, from the acting pass (None after uniformly random actions)
        self._acting_reward_features: th.Tensor | None = None

        if _init_setup_model:
            self._setup_model()

    @classmethod
    def _default_policy_kwargs(cls, policy: str | type[BasePolicy], policy_kwargs: dict[str, Any] | None) -> dict[str, Any]:
        """
        The user's ``policy_kwargs`` over SU's defaults for its own policies (``DEFAULT_POLICY_KWARGS`` and DQN's
        torso); other policy classes get them unchanged.
        """
        given = {} if policy_kwargs is None else dict(policy_kwargs)
        policy_class = cls.policy_aliases.get(policy, policy) if isinstance(policy, str) else policy
        if policy_class not in (MlpPolicy, CnnPolicy, MultiInputPolicy):
            return given
        extractor = given.get("features_extractor_class", NatureCNN if policy_class is CnnPolicy else None)
        defaults = {**DEFAULT_POLICY_KWARGS, "net_arch": [] if extractor is NatureCNN else [64, 64]}
        return {**copy.deepcopy(defaults), **given}

    def _setup_model(self) -> None:
        super()._setup_model()
        self._create_aliases()
        # Copy running stats, see https://github.com/DLR-RM/stable-baselines3/issues/996
        self.batch_norm_stats: list[th.Tensor] = get_parameters_by_name(self.su_net, ["running_"])
        self.batch_norm_stats_target: list[th.Tensor] = get_parameters_by_name(self.su_net_target, ["running_"])
        self.policy.posterior.reset(self.prior_variance, self.n_envs, self.covariance_scale)
        if self.n_envs > self.target_update_interval:
            warnings.warn(
                "The number of environments used is greater than the target network "
                f"update interval ({self.n_envs} > {self.target_update_interval}), "
                "therefore the target network will be updated after each call to env.step() "
                f"which corresponds to {self.n_envs} steps."
            )

    def _create_aliases(self) -> None:
        self.su_net = self.policy.su_net
        self.su_net_target = self.policy.su_net_target
        self.q_net = self.policy.q_net
        self.q_net_target = self.policy.q_net_target

    def _on_step(self) -> None:
        """Update the target network every ``target_update_interval`` steps."""
        self._n_calls += 1
        # Account for multiple environments: each call to step() corresponds to n_envs transitions
        if self._n_calls % max(self.target_update_interval // self.n_envs, 1) == 0:
            polyak_update(self.su_net.parameters(), self.su_net_target.parameters(), self.tau)
            polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        Thompson sampling: environment i acts greedily on ``psi^T (w + eps_i)``, its own draw.
        Before ``learning_starts`` the actions are uniformly random, as in SB3's off-policy warm-up.
        """
        self._acting_reward_features = None
        if self.num_timesteps < learning_starts:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        assert self._last_obs is not None, "self._last_obs was not set"
        self._n_action_calls += 1
        compare = self._n_action_calls % self.disagreement_every == 0
        obs, _ = self.policy.obs_to_tensor(self._last_obs)
        with th.no_grad():
            actions, mean_actions, self._acting_reward_features = self.policy.thompson_actions(
                obs, self.policy.posterior.thompson_noise, compare
            )
        if mean_actions is not None:
            # Counted on the device, read when the logs are written: no device sync per step
            self._disagreement.add(actions, mean_actions)
        action = actions.cpu().numpy()
        return action, action

    def observe_rewards(
        self,
        observations: np.ndarray | dict[str, np.ndarray],
        actions: np.ndarray,
        rewards: np.ndarray,
        reward_features: th.Tensor | None = None,
    ) -> None:
        """
        Add ``(phi(s, a), r)`` of the last environment step to the BLR statistics, phi as computed when acting.

        :param observations: s, the observations the actions were taken in (one row per environment)
        :param actions: a, shape (n_envs,)
        :param rewards: r, shape (n_envs,)
        :param reward_features: phi(s, a) of these actions, shape (n_envs, d), when acting computed it already
            (default: computed here from ``observations``)
        """
        if reward_features is None:
            reward_features = self._taken_reward_features(observations, actions)
        reward_tensor = th.as_tensor(np.asarray(rewards, dtype=np.float64).reshape(-1), device=self.device)
        # Checked before anything is added (one synchronisation, which acting has already made): a non-finite phi
        # means non-finite network weights, and the statistics keep what they held
        if not bool(th.isfinite(reward_features).all() & th.isfinite(reward_tensor).all()):
            raise blr.NonFiniteStatisticsError(
                f"SU at step {self.num_timesteps}: the reward features phi(s, a) or rewards of this step are not finite "
                "(non-finite network weights?); the posterior statistics were left as they were"
            )
        stats = self.policy.posterior.statistics()
        # Every earlier observation ages by one step per environment that just stepped
        stats.decay((1.0 - self.posterior_decay) ** reward_tensor.shape[0])
        stats.update(reward_features, None, reward_tensor, check_finite=False)

    def _taken_reward_features(self, observations: Any, actions: Any) -> th.Tensor:
        """phi(s, a) of the actions taken, from the network as it is now: shape (N, d)."""
        obs, _ = self.policy.obs_to_tensor(observations)
        action_tensor = th.as_tensor(np.asarray(actions).reshape(-1), device=self.device).long()
        with th.no_grad():
            phi, _ = self.su_net.features(obs)
        return phi[th.arange(phi.shape[0], device=self.device), action_tensor]

    def resample_weights(self, indices: list[int] | None = None) -> None:
        """
        Refresh ``Sigma`` from the statistics and redraw the Thompson noise, one draw per environment.

        Statistics that are finite but cannot be factorised even with jitter (no data gives such a Gram matrix; an
        overwritten state can) keep the previous ``Sigma``: warned about and counted in ``posterior/n_failures``.

        :param indices: redraw only the noise of these environments (default: all)
        :raises NonFiniteStatisticsError: if the statistics are not finite
        """
        posterior = self.policy.posterior
        if posterior.n_samples != self.n_envs:
            # Loaded with another number of environments: one Thompson draw per environment
            posterior.thompson_noise = th.zeros(self.n_envs, posterior.features_dim, device=self.device)
            indices = None
        if not bool(th.isfinite(posterior.gram).all() & th.isfinite(posterior.feature_target).all()):
            raise blr.NonFiniteStatisticsError(
                f"SU at step {self.num_timesteps}: the posterior statistics are not finite (as loaded or set from outside)"
            )
        try:
            posterior.refresh(self.prior_variance, self.noise_variance)
        except th.linalg.LinAlgError as error:
            self.n_posterior_failures += 1
            warnings.warn(f"SU at step {self.num_timesteps}: posterior refresh failed, previous Sigma kept: {error}")
        posterior.resample(indices=indices, covariance_scale=self.covariance_scale)
        self.n_thompson_resamples += self.n_envs if indices is None else len(indices)

    def dump_logs(self) -> None:
        """SB3's logs, with the Thompson/mean disagreement and the posterior's diagnostics (read here, not per step)."""
        rate = self._disagreement.pop()
        if rate is not None:
            self.logger.record("rollout/thompson_disagreement", rate)
        posterior = self.policy.posterior
        share = blr.prior_share(posterior.statistics(), self.prior_variance, self.noise_variance)
        self.logger.record("posterior/prior_share", share.item())
        self.logger.record("posterior/n_observations", int(posterior.counts.item()))
        self.logger.record("posterior/n_resamples", self.n_thompson_resamples)
        self.logger.record("posterior/n_failures", self.n_posterior_failures)
        super().dump_logs()

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """
        One optimizer step per gradient step on the sum of SU's reward, successor-feature and Q losses. The draws for
        ``pi_hat`` use ``Sigma`` as of the last Thompson draw (at most one episode old with per-episode draws).
        """
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        # Loss terms, pi_hat entropy and live phi units per gradient step, kept as tensors (one synchronisation at the end)
        diagnostics: list[th.Tensor] = []
        # As BDQN: the optimizer moments of rarely-active units decay into slow float32 denormals on CPU.
        with flushed_denormals(self.device):
            for _ in range(gradient_steps):
                data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
                reward_loss, successor_loss, q_loss, entropy, active = self.losses(data)
                loss = reward_loss + successor_loss + q_loss
                diagnostics.append(th.stack([reward_loss.detach(), successor_loss.detach(), q_loss.detach(), entropy, active]))

                self.policy.optimizer.zero_grad()
                loss.backward()
                if self.max_grad_norm is not None:
                    th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        reward_loss_mean, successor_loss_mean, q_loss_mean, entropy_mean, active_mean = (
            th.stack(diagnostics).mean(dim=0).tolist()
        )
        self.logger.record("train/reward_loss", reward_loss_mean)
        self.logger.record("train/successor_loss", successor_loss_mean)
        self.logger.record("train/q_loss", q_loss_mean)
        self.logger.record("train/loss", reward_loss_mean + successor_loss_mean + q_loss_mean)
        self.logger.record("train/policy_entropy", entropy_mean)
        self.logger.record("train/reward_features_active", active_mean)

    def losses(self, data: ReplayBufferSamples) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor, th.Tensor]:
        """
        SU's three losses on one minibatch, and two diagnostics: the mean entropy of ``pi_hat`` at s', and the share
        of phi's |A| d units that are positive on at least one observation of the batch (0: phi = 0 there, so the
        reward regression has no gradient and the posterior gets no data; the head ends in a ReLU, and units that are
        off on every state stay off).

        :param data: Replay samples
        :return: ``(reward_loss, successor_loss, q_loss, policy_entropy, reward_features_active)``
        """
        rows = th.arange(data.actions.shape[0], device=self.device)
        actions = data.actions.long().reshape(-1)
        phi, psi = self.su_net.features(data.observations)
        phi_taken, psi_taken = phi[rows, actions], psi[rows, actions]
        weights = self.su_net.reward_weights
        with th.no_grad():
            next_psi = self.su_net_target.successor_features(data.next_observations)
            # The w of the Q target and of pi_hat's means: the target network's (the Atari code's is the online one)
            next_weights = self.su_net_target.reward_weights
            probabilities = self.policy_probabilities(next_psi, next_weights)
            successor_targets, q_targets = expected_sarsa_targets(
                phi_taken.detach(), data.rewards, next_psi, probabilities, next_weights, data.dones, self.gamma
            )
            entropy = -(probabilities * probabilities.clamp_min(1e-12).log()).sum(dim=1).mean()
        if not self.detach_reward_features:
            # The Atari code's phi term with its gradient, so the successor-feature loss trains phi too (adds exactly 0)
            successor_targets = successor_targets + (phi_taken - phi_taken.detach())
        reward_prediction = phi_taken @ weights
        rewards = data.rewards.reshape(-1)
        if self.reward_loss == "huber":
            reward_loss = F.smooth_l1_loss(reward_prediction, rewards)
        else:
            reward_loss = F.mse_loss(reward_prediction, rewards)
        successor_loss = F.smooth_l1_loss(psi_taken, successor_targets)
        q_loss = F.smooth_l1_loss((psi_taken @ weights).unsqueeze(-1), q_targets)
        with th.no_grad():
            active = (phi.flatten(1) > 0).any(dim=0).float().mean()
        return reward_loss, successor_loss, q_loss, entropy, active

    def policy_probabilities(self, successor_features: th.Tensor, weights: th.Tensor) -> th.Tensor:
        """
        ``pi_hat(a | s)``, the probability that a is greedy under a Thompson draw, from ``n_policy_samples`` draws
        centred on ``psi^T w``: independent normals per action with ``policy_noise_scale`` times each Q's posterior std
        (``policy_draws="independent"``), or joint draws of w with ``policy_noise_scale^2 Sigma`` (``"joint"``).

        :param successor_features: psi(s, a), shape (N, |A|, d)
        :param weights: w, the centre of the draws, shape (d,)
        :return: Probabilities, shape (N, |A|)
        """
        if self.policy_draws == "joint":
            noise = self.policy.posterior.draw_noise(self.n_policy_samples, self.policy_noise_scale**2)
            return joint_thompson_probabilities(successor_features, weights + noise.to(weights.dtype))
        means = successor_features @ weights
        stds = self.policy_noise_scale * self.policy.posterior.q_std(successor_features).to(means.dtype)
        return thompson_probabilities(means, stds, self.n_policy_samples)

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        """Install the non-finite data check and :class:`SUPosteriorCallback` before the user's callbacks."""
        return install_callbacks(self, [SUPosteriorCallback()], callback, progress_bar)

    def learn(
        self: SelfSU,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "SU",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfSU:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        """
        SB3's set-up, and a fresh Thompson draw for every environment when it resets them (``reset_num_timesteps`` or
        no last observation, as after ``load``) after steps were taken on the current draws, so that no episode starts
        on the rest of a draw; also when the number of environments changed.
        """
        resets_envs = reset_num_timesteps or self._last_obs is None
        redraw = (resets_envs and self.num_timesteps > 0) or self.policy.posterior.n_samples != self.n_envs
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        if redraw:
            self.resample_weights()
        return result

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """
        SB3's rollout; with an episode unit and several environments (which SB3 refuses), one step of all of them at a
        time until ``train_freq.frequency`` episodes have ended in any of them, as one rollout for the callbacks.
        """
        if train_freq.unit != TrainFrequencyUnit.EPISODE or env.num_envs == 1:
            return super().collect_rollouts(
                env, callback, train_freq, replay_buffer, action_noise, learning_starts, log_interval
            )
        one_step = TrainFreq(1, TrainFrequencyUnit.STEP)
        steps_only = _StepsOnly(callback)
        callback.on_rollout_start()
        n_steps = n_episodes = 0
        while n_episodes < train_freq.frequency:
            rollout = super().collect_rollouts(
                env, steps_only, one_step, replay_buffer, action_noise, learning_starts, log_interval
            )
            n_steps += rollout.episode_timesteps
            n_episodes += rollout.n_episodes
            if not rollout.continue_training:
                return RolloutReturn(n_steps, n_episodes, continue_training=False)
        callback.on_rollout_end()
        return RolloutReturn(n_steps, n_episodes, continue_training=True)

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "su_net",
            "su_net_target",
            "q_net",
            "q_net_target",
            "_disagreement",
            "_acting_reward_features",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer"], []


class _StepsOnly(BaseCallback):
    """Forwards the steps of one-step rollouts to ``callback``, not their start and end (one rollout of several)."""

    def __init__(self, callback: BaseCallback) -> None:
        super().__init__()
        self.callback = callback

    def update_locals(self, locals_: dict[str, Any]) -> None:
        self.callback.update_locals(locals_)

    def on_step(self) -> bool:
        return self.callback.on_step()

    def _on_step(self) -> bool:
        return True


class SUPosteriorCallback(BaseCallback):
    """
    SU's schedules, keyed to ``model.num_timesteps`` (so they continue across ``learn(reset_num_timesteps=False)``
    and save/load). At every environment step: add ``(phi(s, a), r)`` to the BLR statistics, then redraw the
    Thompson noise of every environment if ``model.sample_interval`` was crossed, else (with
    ``model.resample_on_episode_end``) of each environment whose episode just ended. It runs before the transition is
    stored, when ``model._last_obs`` is still s, and before a draw, so the draw after the last step of an episode
    already knows that step's reward.
    """

    model: SU

    def _on_step(self) -> bool:
        model = self.model
        assert model._last_obs is not None
        model.observe_rewards(
            model._last_obs, self.locals["buffer_actions"], self.locals["rewards"], model._acting_reward_features
        )
        if model.sample_interval is not None and crossed_multiple(self.num_timesteps, model.n_envs, model.sample_interval):
            model.resample_weights()
        elif model.resample_on_episode_end:
            ended = np.flatnonzero(self.locals["dones"])
            if ended.size > 0:
                model.resample_weights(indices=ended.tolist())
        return True
