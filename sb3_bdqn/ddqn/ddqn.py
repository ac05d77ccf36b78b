"""Double DQN: Stable-Baselines3's DQN with the double-Q learning target."""

import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import MaybeCallback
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
    See :class:`stable_baselines3.DQN` for the parameters; the numeric ones are checked when the model is built.
    """

    def _setup_model(self) -> None:
        check_off_policy_arguments(
            self.learning_rate,
            self.buffer_size,
            self.learning_starts,
            self.batch_size,
            self.tau,
            self.gamma,
            self.train_freq,
            self.gradient_steps,
            self.n_steps,
            self.target_update_interval,
            self.max_grad_norm,
            self._stats_window_size,
            self.verbose,
            self.seed,
            max_grad_norm_optional=False,
        )
        for name in ("exploration_fraction", "exploration_initial_eps", "exploration_final_eps"):
            check_float(name, getattr(self, name), low=0.0, high=1.0)
        super()._setup_model()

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
