import math
import numbers
import time
import warnings
from typing import Any, ClassVar, Literal, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, PyTorchObs, Schedule
from stable_baselines3.common.utils import get_parameters_by_name, polyak_update
from torch.nn import functional as F

from sb3_bdqn.bdqn.policies import BDQNPolicy, BLRQNetwork, CnnPolicy, FeatureNetwork, MlpPolicy, MultiInputPolicy
from sb3_bdqn.common import blr
from sb3_bdqn.common.callbacks import PosteriorUpdateCallback, ThompsonSamplingCallback, install_callbacks
from sb3_bdqn.common.diagnostics import DisagreementCounter
from sb3_bdqn.common.numerics import flushed_denormals
from sb3_bdqn.common.save_util import CheckedLoadMixin
from sb3_bdqn.common.validation import check_float, check_int, check_off_policy_arguments, got

SelfBDQN = TypeVar("SelfBDQN", bound="BDQN")

#: The paper's "RMSProp, momentum 0.95" as in the authors' code and the DQN setting it refers to
PAPER_RMSPROP_KWARGS: dict[str, Any] = dict(alpha=0.95, momentum=0.95, eps=0.01, centered=True)


class BDQN(CheckedLoadMixin, OffPolicyAlgorithm):
    """
    Bayesian Deep Q-Network (BDQN): a DQN torso with a Bayesian linear regression last layer,
    exploring by Thompson sampling instead of epsilon-greedy.
    Paper: Azizzadenesheli, Brunskill & Anandkumar, "Efficient Exploration through Bayesian Deep Q-Networks"
    (https://arxiv.org/abs/1802.04412). Defaults are the paper's Atari settings (Sec. VI) except
    ``learning_starts`` (SB3's DQN default) and ``max_grad_norm`` (SB3's DQN default; the paper does not clip).

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, ...)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: The learning rate, it can be a function of the current progress remaining (from 1 to 0).
        0.0025 with RMSProp in the paper.
    :param buffer_size: size of the replay buffer (1M in the paper)
    :param learning_starts: how many steps of the model to collect transitions for before learning starts
    :param batch_size: Minibatch size for each gradient update (32 in the paper)
    :param tau: the soft update coefficient ("Polyak update", between 0 and 1) default 1 for hard update
    :param gamma: the discount factor (0.99 in the paper)
    :param train_freq: Update the model every ``train_freq`` steps (4 in the paper). Alternatively pass a tuple of
        frequency and unit like ``(5, "step")`` or ``(2, "episode")``.
    :param gradient_steps: How many gradient steps to do after each rollout.
        Set to ``-1`` means to do as many gradient steps as steps done in the environment during the rollout.
    :param replay_buffer_class: Replay buffer class to use (for instance ``HerReplayBuffer``).
        If ``None``, it will be automatically selected.
    :param replay_buffer_kwargs: Keyword arguments to pass to the replay buffer on creation.
    :param optimize_memory_usage: Enable a memory efficient variant of the replay buffer
        at a cost of more complexity.
    :param n_steps: When n_step > 1, uses n-step return (with the NStepReplayBuffer) when updating the torso
        and the posterior.
    :param target_update_interval: update the target torso every ``target_update_interval`` environment steps
        (T_target = 10k in the paper).
    :param sample_interval: redraw the Thompson weights ``W`` every ``sample_interval`` environment steps
        (T_sample = 1k in the paper).
    :param posterior_update_interval: recompute the BLR posterior every ``posterior_update_interval``
        environment steps (T_bayes = 10 * T_target = 100k in the paper). Before the first T_bayes the posterior is
        also refreshed once learning starts (at ``max(learning_starts, batch_size)`` steps) and then at doubling step
        counts (not in the paper: without these warm-up refreshes a run shorter than T_bayes would act on the prior
        throughout).
    :param posterior_batch_size: number of replay transitions drawn uniformly for each posterior update
        (B = 100k in the paper; ``min(B, replay size)`` when the buffer holds fewer).
    :param prior_variance: prior variance s^2 of every BLR weight (0.001 in the paper)
    :param noise_variance: noise variance s_eps^2 of the regression targets (1 in the paper), or ``"auto"`` to
        estimate it at every posterior refresh from the residuals of the fit (:func:`sb3_bdqn.common.blr.residual_variance`,
        empirical Bayes; not in the paper), starting from 1 (``"auto_0.1"`` starts from 0.1), as SAC's
        ``ent_coef="auto"``. The variance in use is logged as ``posterior/noise_variance``, the residual variance of
        every refresh as ``posterior/residual_variance``.
    :param covariance_scale: factor on the posterior covariance when drawing ``W`` (1 in the paper;
        the authors' code uses 0.001). 0 acts greedily on the posterior mean.
    :param loss_weights: weights of the torso's prediction ``[W^T phi(x)]_a`` in the loss: ``"sample"``, the
        Thompson draw (paper, Algorithm 1 line 14), or ``"mean"``, the posterior mean (authors' code).
    :param loss: ``"mse"``, the squared error of Algorithm 1 line 14 (paper and authors' code), or ``"huber"``,
        the smooth L1 loss of SB3's DQN.
    :param resample_on_episode_end: also redraw an environment's Thompson weights when its episode ends
        (not in the paper; one draw per episode is the classic form of posterior sampling).
    :param max_grad_norm: The maximum value for the gradient clipping (if None, no clipping)
    :param stats_window_size: Window size for the rollout logging, specifying the number of episodes to average
        the reported success rate, mean episode length, and mean reward over
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation. Without ``optimizer_class``
        the paper's optimizer is used: RMSProp with momentum 0.95 (``alpha=0.95, eps=0.01, centered=True``, as
        in the authors' code and the DQN setting the paper refers to).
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
    # Options of earlier versions (what they now always do), which files saved by them hold
    retired_settings: ClassVar[dict[str, Any]] = {
        "posterior_warmup": True,
        "posterior_target_weights": "mean",
        "double_q": True,
    }
    # Samples per batched pass of a posterior update (None: as many as hold ~2M observation values, 64 to 4096):
    # bounds its memory, not its result.
    posterior_chunk_size: int | None = None
    # Every n-th acting step also computes the mean-greedy actions, to log rollout/thompson_disagreement:
    # an unbiased estimate that keeps the per-step cost at DQN's.
    disagreement_every: int = 8
    # Eq. 9 needs the online torso at x' too: True runs x and x' as one stacked batch (half the kernel launches),
    # False as two passes (no backward work for the x' rows). Same result. None: stacked on accelerators, where
    # small batches are launch-bound; two passes on CPU, where they measured faster (benchmarks/overhead.py).
    double_q_joint_pass: bool | None = None
    feature_net: FeatureNetwork
    feature_net_target: FeatureNetwork
    q_net: BLRQNetwork
    q_net_target: BLRQNetwork
    policy: BDQNPolicy

    def __init__(
        self,
        policy: str | type[BDQNPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 0.0025,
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
        target_update_interval: int = 10_000,
        sample_interval: int = 1_000,
        posterior_update_interval: int = 100_000,
        posterior_batch_size: int = 100_000,
        prior_variance: float = 0.001,
        noise_variance: float | str = 1.0,
        covariance_scale: float = 1.0,
        loss_weights: Literal["sample", "mean"] = "sample",
        loss: Literal["mse", "huber"] = "mse",
        resample_on_episode_end: bool = False,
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
        for name, value in (
            ("sample_interval", sample_interval),
            ("posterior_update_interval", posterior_update_interval),
            ("posterior_batch_size", posterior_batch_size),
        ):
            check_int(name, value)
        check_float("prior_variance", prior_variance, low=0.0, low_open=True)
        learns_noise_variance, initial_noise_variance = parse_noise_variance(noise_variance)
        check_float("covariance_scale", covariance_scale, low=0.0)
        if loss_weights not in ("sample", "mean"):
            raise ValueError(f"loss_weights must be 'sample' (paper) or 'mean' (authors' code), got {loss_weights!r}")
        if loss not in ("mse", "huber"):
            raise ValueError(f"loss must be 'mse' or 'huber', got {loss!r}")
        # Never mutate the caller's dict (it may be reused, e.g. for a DQN baseline).
        policy_kwargs = {} if policy_kwargs is None else dict(policy_kwargs)
        if "optimizer_class" not in policy_kwargs:
            # The paper's RMSProp; the user's optimizer_kwargs refine it rather than replace it.
            policy_kwargs["optimizer_class"] = th.optim.RMSprop
            policy_kwargs["optimizer_kwargs"] = {**PAPER_RMSPROP_KWARGS, **(policy_kwargs.get("optimizer_kwargs") or {})}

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
            n_steps=n_steps,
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
        self.posterior_update_interval = posterior_update_interval
        self.posterior_batch_size = posterior_batch_size
        self.prior_variance = prior_variance
        self.noise_variance = noise_variance
        self.learns_noise_variance = learns_noise_variance
        # With noise_variance="auto": the s_eps^2 of the posterior in use, the latest refresh's estimate
        self.noise_variance_estimate = initial_noise_variance
        self.covariance_scale = covariance_scale
        self.loss_weights = loss_weights
        self.loss = loss
        self.resample_on_episode_end = resample_on_episode_end
        self.max_grad_norm = max_grad_norm
        # For updating the target network with multiple envs:
        self._n_calls = 0
        # Schedule counters, pickled with the model
        self.n_posterior_updates = 0
        self.n_thompson_resamples = 0
        self.n_posterior_failures = 0
        self.posterior_update_pending = False
        self._n_action_calls = 0
        self._disagreement = DisagreementCounter()

        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        self._create_aliases()
        # Copy running stats, see https://github.com/DLR-RM/stable-baselines3/issues/996
        self.batch_norm_stats = get_parameters_by_name(self.feature_net, ["running_"])
        self.batch_norm_stats_target = get_parameters_by_name(self.feature_net_target, ["running_"])
        self._torso_is_trainable = any(parameter.requires_grad for parameter in self.feature_net.parameters())
        self.policy.blr_head.reset_to_prior(self.prior_variance, self.n_envs, self.covariance_scale)
        if self.n_envs > self.target_update_interval:
            warnings.warn(
                "The number of environments used is greater than the target network "
                f"update interval ({self.n_envs} > {self.target_update_interval}), "
                "therefore the target network will be updated after each call to env.step() "
                f"which corresponds to {self.n_envs} steps."
            )

    def _create_aliases(self) -> None:
        self.feature_net = self.policy.feature_net
        self.feature_net_target = self.policy.feature_net_target
        self.q_net = self.policy.q_net
        self.q_net_target = self.policy.q_net_target

    def _on_step(self) -> None:
        """Update the target torso every ``target_update_interval`` steps (Algorithm 1 line 15-16)."""
        self._n_calls += 1
        # Account for multiple environments: each call to step() corresponds to n_envs transitions
        if self._n_calls % max(self.target_update_interval // self.n_envs, 1) == 0:
            polyak_update(self.feature_net.parameters(), self.feature_net_target.parameters(), self.tau)
            polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        Thompson sampling (Algorithm 1 line 8): environment i acts greedily on its own draw ``W_i``.
        Before ``learning_starts`` the actions are uniformly random, as in SB3's off-policy warm-up.
        """
        if self.num_timesteps < learning_starts:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        assert self._last_obs is not None, "self._last_obs was not set"
        self._n_action_calls += 1
        compare = self._n_action_calls % self.disagreement_every == 0
        obs, _ = self.policy.obs_to_tensor(self._last_obs)
        with th.no_grad():
            actions, mean_actions = self.policy.thompson_actions(obs, self.policy.blr_head.thompson_weights, compare)
        if mean_actions is not None:
            # Counted on the device, read when the logs are written: no device sync per step
            self._disagreement.add(actions, mean_actions)
        action = actions.cpu().numpy()
        return action, action

    def dump_logs(self) -> None:
        """SB3's logs, with the Thompson/mean disagreement since the last dump (read here, not per step)."""
        rate = self._disagreement.pop()
        if rate is not None:
            self.logger.record("rollout/thompson_disagreement", rate)
        super().dump_logs()

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """Train the torso with the double-DQN loss of Algorithm 1 line 12-14; the BLR weights stay fixed."""
        if not self._torso_is_trainable:
            return  # a fixed feature map: only the posterior learns
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        head = self.policy.blr_head
        prediction_weights = head.thompson_weights[0] if self.loss_weights == "sample" else head.posterior_mean

        losses = []
        # Small gradients (prior variance 1e-3) drive the optimizer moments into slow float32 denormals on CPU.
        with flushed_denormals(self.device):
            for _ in range(gradient_steps):
                replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
                # For n-step replay, discount factor is gamma**n_steps (when no early termination)
                discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
                features, next_features = self._online_features(replay_data.observations, replay_data.next_observations)
                with th.no_grad():
                    target_q_values = self._regression_targets(
                        replay_data.next_observations, replay_data.rewards, replay_data.dones, discounts, next_features
                    )
                current_q_values = head.q_values(features, prediction_weights)
                current_q_values = th.gather(current_q_values, dim=1, index=replay_data.actions.long())
                if self.loss == "mse":
                    loss = F.mse_loss(current_q_values, target_q_values)
                else:
                    loss = F.smooth_l1_loss(current_q_values, target_q_values)
                losses.append(loss.detach())  # read once after the loop: no device sync per gradient step

                self.policy.optimizer.zero_grad()
                loss.backward()
                if self.max_grad_norm is not None:
                    th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()

        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", th.stack(losses).mean().item())

    def _online_features(self, observations: PyTorchObs, next_observations: PyTorchObs) -> tuple[th.Tensor, th.Tensor]:
        """
        ``phi(x)`` (with gradient) and, for Eq. 9's ``a_hat``, ``phi(x')`` (without), from the online torso.

        ``double_q_joint_pass``: one pass over x and x' stacked (one call per layer, half the launches), or
        a gradient pass over x and a no-grad pass over x' (the backward then skips the x' rows).
        """
        joint = self.device.type != "cpu" if self.double_q_joint_pass is None else self.double_q_joint_pass
        if joint:
            features, next_features = self.feature_net(_concat_observations(observations, next_observations)).chunk(2)
            return features, next_features.detach()
        with th.no_grad():
            next_features = self.feature_net(next_observations)
        return self.feature_net(observations), next_features

    def _regression_targets(
        self,
        next_observations: Any,
        rewards: th.Tensor,
        dones: th.Tensor,
        discounts: th.Tensor | float,
        online_next_features: th.Tensor | None = None,
        target_is_online: bool = False,
    ) -> th.Tensor:
        """
        ``y = r + gamma * [W_target^T phi_target(x')]_a_hat`` with ``a_hat = argmax_a [W^T phi(x')]_a`` (Eq. 9), ``W``
        the Thompson draw of environment 0.

        :param online_next_features: ``phi(x')`` of the online torso when already computed
        :param target_is_online: the target torso equals the online one, so one forward pass serves both
        """
        head = self.policy.blr_head
        if online_next_features is None:
            online_next_features = self.feature_net(next_observations)
        next_actions = head.q_values(online_next_features, head.thompson_weights[0]).argmax(dim=1, keepdim=True)
        target_features = online_next_features if target_is_online else self.feature_net_target(next_observations)
        next_q_values = th.gather(head.q_values(target_features, head.target_weights), dim=1, index=next_actions)
        return rewards + (1 - dones) * discounts * next_q_values

    def _target_is_online(self) -> bool:
        """Whether the target torso is an exact copy of the online one (right after a hard update)."""
        online, target = self.feature_net.state_dict(), self.feature_net_target.state_dict()
        return all(th.equal(online[key], target[key]) for key in online)

    def posterior_chunk_samples(self) -> int:
        """Samples per batched pass of a posterior update (``posterior_chunk_size``, else from the observation size)."""
        if self.posterior_chunk_size is not None:
            return self.posterior_chunk_size
        spaces_ = (
            self.observation_space.spaces.values()
            if isinstance(self.observation_space, spaces.Dict)
            else [self.observation_space]
        )
        values_per_obs = sum(int(np.prod(space.shape or (1,))) for space in spaces_)
        return int(np.clip(2**21 // max(values_per_obs, 1), 64, 4096))

    def update_posterior(self) -> None:
        """
        Recompute the BLR posterior from ``min(B, replay size)`` uniformly drawn transitions (Eq. 5):
        features from the current torso, targets from the target torso and ``W_target``; then set
        ``W_target`` to the posterior mean and redraw ``W`` (with ``resample_on_episode_end``, each environment
        redraws at the end of its episode instead, so a draw lasts a whole episode).

        The transitions are streamed in chunks into float64 sufficient statistics: the memory beyond those
        (|A| d^2 doubles) is one chunk's, whatever B. Non-finite features or targets are refused with
        :class:`~sb3_bdqn.common.blr.NonFiniteStatisticsError`; statistics that cannot be factorised even with jitter
        leave the previous posterior in place, warned about and logged (``posterior/n_failures``).

        :raises NonFiniteStatisticsError: if the features or targets of the sampled transitions are not finite
        """
        assert self.replay_buffer is not None, "update_posterior needs a replay buffer"
        self.posterior_update_pending = False
        n_transitions = min(self.posterior_batch_size, self.replay_buffer.size() * self.n_envs)
        if n_transitions == 0:
            return
        start_time = time.perf_counter()
        head = self.policy.blr_head
        self.policy.set_training_mode(False)
        target_is_online = self._target_is_online()
        stats = blr.BLRStatistics(head.n_actions, head.features_dim, device=self.device)
        chunk_size = self.posterior_chunk_samples()
        # The first chunk is kept to estimate the mean predictive std once the posterior is known.
        first_features, first_actions = None, None
        try:
            with th.no_grad():
                for start in range(0, n_transitions, chunk_size):
                    data = self.replay_buffer.sample(min(chunk_size, n_transitions - start), env=self._vec_normalize_env)
                    discounts = data.discounts if data.discounts is not None else self.gamma
                    features = self.feature_net(data.observations)
                    targets = self._regression_targets(
                        data.next_observations,
                        data.rewards,
                        data.dones,
                        discounts,
                        self.feature_net(data.next_observations),
                        target_is_online,
                    )
                    stats.update(features, data.actions, targets)
                    if first_features is None:
                        first_features, first_actions = features, data.actions
                noise_variance = self.noise_variance_estimate if self.learns_noise_variance else float(self.noise_variance)
                mean, precision_cholesky = blr.posterior(stats, self.prior_variance, noise_variance)
                if not bool(th.isfinite(mean).all()):
                    raise blr.NonFiniteStatisticsError("the posterior mean is not finite")
                residual_variance = blr.residual_variance(stats, mean)
                if self.learns_noise_variance and residual_variance is not None:
                    # One fixed-point step from the previous estimate (the mean depends on s_eps^2 only through the
                    # ridge term s_eps^2 / s^2)
                    noise_variance = float(residual_variance)
                    mean, precision_cholesky = blr.posterior(stats, self.prior_variance, noise_variance)
                    if not bool(th.isfinite(mean).all()):
                        raise blr.NonFiniteStatisticsError("the posterior mean is not finite")
        except blr.NonFiniteStatisticsError as error:
            raise blr.NonFiniteStatisticsError(
                f"BDQN at step {self.num_timesteps}: posterior refresh refused, {error} (the torso's features of the "
                "replay or its targets are not finite); the previous posterior is kept"
            ) from error
        except th.linalg.LinAlgError as error:
            self.n_posterior_failures += 1
            warnings.warn(f"BDQN at step {self.num_timesteps}: posterior update skipped, previous posterior kept: {error}")
            self._record("posterior/n_failures", self.n_posterior_failures)
            return
        head.set_posterior(mean, precision_cholesky)
        if self.learns_noise_variance:
            self.noise_variance_estimate = noise_variance
        if not self.resample_on_episode_end:
            head.resample(n_samples=self.n_envs, covariance_scale=self.covariance_scale)
        self.n_posterior_updates += 1

        assert first_features is not None and first_actions is not None
        std = blr.predictive_std(precision_cholesky, first_features, first_actions).mean().item()
        self._record("posterior/n_updates", self.n_posterior_updates)
        self._record("posterior/update_time_s", time.perf_counter() - start_time)
        self._record("posterior/batch_size", n_transitions)
        self._record("posterior/predictive_std", std)
        self._record("posterior/prior_share", blr.prior_share(stats, self.prior_variance, noise_variance).max().item())
        self._record("posterior/noise_variance", noise_variance)
        if residual_variance is not None:
            self._record("posterior/residual_variance", float(residual_variance))

    def posterior_warmup_steps(self) -> list[int]:
        """
        Step counts of the warm-up refreshes: ``s, 2s, 4s, ...`` below ``posterior_update_interval``, from
        ``s = max(learning_starts, batch_size)``.
        """
        steps, step = [], max(self.learning_starts, self.batch_size, 1)
        while step < self.posterior_update_interval:
            steps.append(step)
            step *= 2
        return steps

    def resample_weights(self, indices: list[int] | None = None) -> None:
        """
        Draw new Thompson weights ``W ~ N(W_target, covariance_scale * Cov)``, one set per environment.

        :param indices: redraw only the weights of these environments (default: all)
        """
        self.policy.blr_head.resample(
            n_samples=self.n_envs if indices is None else None, indices=indices, covariance_scale=self.covariance_scale
        )
        if indices is None:
            self.n_thompson_resamples += 1

    def _record(self, key: str, value: float) -> None:
        # update_posterior may be called outside learn(), before a logger exists
        if hasattr(self, "_logger"):
            self.logger.record(key, value)

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        """Install the non-finite data check, the posterior-update and Thompson-sampling callbacks before the user's."""
        return install_callbacks(self, [PosteriorUpdateCallback(), ThompsonSamplingCallback()], callback, progress_bar)

    def learn(
        self: SelfBDQN,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "BDQN",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfBDQN:
        if self.policy.blr_head.n_samples != self.n_envs:
            # Loaded with another number of environments: one Thompson draw per environment
            self.policy.blr_head.resample(n_samples=self.n_envs, covariance_scale=self.covariance_scale)
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def set_parameters(
        self,
        load_path_or_dict: str | dict[str, Any],
        exact_match: bool = True,
        device: th.device | str = "auto",
    ) -> None:
        """
        SB3's ``set_parameters``, refusing early (and clearly) an optimizer state saved by another optimizer class,
        which torch would accept and then fail on at the first gradient step.
        """
        params = load_path_or_dict
        if not isinstance(params, dict):
            _, params, _ = load_from_zip_file(params, device=device, load_data=False)
            assert params is not None
        saved: dict[str, Any] | None = params.get("policy.optimizer")  # type: ignore[assignment]
        if saved is not None and saved.get("param_groups"):
            saved_keys = set(saved["param_groups"][0]) - {"params"}
            own_keys = set(self.policy.optimizer.param_groups[0]) - {"params"}
            if saved_keys != own_keys:
                raise ValueError(
                    f"the saved optimizer state (hyperparameters {sorted(saved_keys)}) was not made by this model's "
                    f"{type(self.policy.optimizer).__name__} ({sorted(own_keys)}): build the model with the saved "
                    "policy_kwargs['optimizer_class'] (BDQN.load does), or load without the optimizer state"
                )
        super().set_parameters(params, exact_match=exact_match, device=device)

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "feature_net",
            "feature_net_target",
            "q_net",
            "q_net_target",
            "_disagreement",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer"], []


def parse_noise_variance(noise_variance: float | str) -> tuple[bool, float]:
    """
    Read BDQN's ``noise_variance`` argument.

    :param noise_variance: a finite positive float, ``"auto"`` or ``"auto_<initial value>"``
    :return: ``(learned, initial value)``
    :raises ValueError: for anything else
    """
    error = ValueError(
        f"noise_variance must be a finite number > 0, 'auto' or 'auto_<initial value>' (e.g. 'auto_0.1'), "
        f"{got(noise_variance)}"
    )
    learned, value = isinstance(noise_variance, str), noise_variance
    if isinstance(noise_variance, str):
        prefix, _, initial = noise_variance.partition("_")
        if prefix != "auto":
            raise error
        try:
            value = float(initial) if initial else 1.0
        except ValueError:
            raise error from None
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value > 0):
        raise error
    return learned, float(value)


def _concat_observations(first: PyTorchObs, second: PyTorchObs) -> PyTorchObs:
    """Stack two observation batches (tensors or dicts of tensors) along the batch dimension."""
    if isinstance(first, dict):
        assert isinstance(second, dict)
        return {key: th.cat([first[key], second[key]]) for key in first}
    assert isinstance(second, th.Tensor)
    return th.cat([first, second])
