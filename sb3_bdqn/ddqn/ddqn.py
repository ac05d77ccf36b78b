"""Double DQN: Stable-Baselines3's DQN with the double-Q learning target."""

from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.dqn.policies import DQNPolicy
from torch.nn import functional as F

from sb3_bdqn.common.callbacks import install_callbacks
from sb3_bdqn.common.save_util import CheckedLoadMixin
from sb3_bdqn.common.validation import check_float, check_off_policy_arguments


class DDQN(CheckedLoadMixin, DQN):
    """
    Double Deep Q-Network (Double DQN)

    Paper: https://arxiv.org/abs/1509.06461

    Identical to :class:`stable_baselines3.DQN` (same constructor, hyperparameters, exploration, n-step returns
    and logged keys) except for the TD target: the online network selects the greedy next action and the
    target network evaluates it,
    ``y = r + (1 - done) * discount * Q_target(s', argmax_a' Q_online(s', a'))``,
    instead of DQN's ``r + (1 - done) * discount * max_a' Q_target(s', a')``.
    See :class:`stable_baselines3.DQN` for the parameters, which have DQN's defaults; the numeric ones are checked
    before anything is built.
    """

    def __init__(
        self,
        policy: str | type[DQNPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-4,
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
        target_update_interval: int = 10000,
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.05,
        max_grad_norm: float = 10,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        check_off_policy_arguments(locals(), max_grad_norm_optional=False)
        for name, value in (
            ("exploration_fraction", exploration_fraction),
            ("exploration_initial_eps", exploration_initial_eps),
            ("exploration_final_eps", exploration_final_eps),
        ):
            check_float(name, value, low=0.0, high=1.0)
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
            replay_buffer_class,
            replay_buffer_kwargs,
            optimize_memory_usage,
            n_steps,
            target_update_interval,
            exploration_fraction,
            exploration_initial_eps,
            exploration_final_eps,
            max_grad_norm,
            stats_window_size,
            tensorboard_log,
            policy_kwargs,
            verbose,
            seed,
            device,
            _init_setup_model,
        )

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        """Install the non-finite data check before the user's callbacks."""
        return install_callbacks(self, [], callback, progress_bar)

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """
        Do ``gradient_steps`` gradient updates on minibatches from the replay buffer, with the double-Q target.

        :param gradient_steps: Number of gradient updates
        :param batch_size: Minibatch size
        """
        # Switch to train mode (this affects batch norm / dropout)
        self.policy.set_training_mode(True)
        # Update learning rate according to schedule
        self._update_learning_rate(self.policy.optimizer)

        losses = []
        for _ in range(gradient_steps):
            # Sample replay buffer
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            # For n-step replay, discount factor is gamma**n_steps (when no early termination)
            discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma

            with th.no_grad():
                # Double Q-learning: the online network picks the greedy next action...
                next_actions = self.q_net(replay_data.next_observations).argmax(dim=1, keepdim=True)
                # ... and the target network evaluates it
                next_q_values = th.gather(self.q_net_target(replay_data.next_observations), dim=1, index=next_actions)
                # 1-step (or n-step) TD target
                target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values

            # Get current Q-values estimates
            current_q_values = self.q_net(replay_data.observations)

            # Retrieve the q-values for the actions from the replay buffer
            current_q_values = th.gather(current_q_values, dim=1, index=replay_data.actions.long())

            # Compute Huber loss (less sensitive to outliers)
            loss = F.smooth_l1_loss(current_q_values, target_q_values)
            losses.append(loss.item())

            # Optimize the policy
            self.policy.optimizer.zero_grad()
            loss.backward()
            # Clip gradient norm
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()

        # Increase update counter
        self._n_updates += gradient_steps

        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))
