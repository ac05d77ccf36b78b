"""
Posterior-refresh and Thompson-resampling schedules, as SB3 callbacks that the algorithm's ``learn`` installs before
the user's callbacks.

They fire when ``model.num_timesteps`` crosses a multiple of their period, so they depend on nothing but the step
counter: repeated ``learn(reset_num_timesteps=False)`` calls and save/load continue the schedule. The models they
drive are described by protocols, so that this module needs no algorithm.
"""

from typing import Protocol

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback, ProgressBarCallback
from stable_baselines3.common.type_aliases import MaybeCallback

from sb3_bdqn.common.finite_data import FiniteDataCallback


class PosteriorModel(Protocol):
    """What :class:`PosteriorUpdateCallback` needs of its model (BDQN has it)."""

    n_envs: int
    posterior_update_interval: int
    posterior_update_pending: bool

    def posterior_warmup_steps(self) -> list[int]: ...

    def update_posterior(self) -> None: ...


class ThompsonModel(Protocol):
    """What :class:`ThompsonSamplingCallback` needs of its model (BDQN has it)."""

    n_envs: int
    sample_interval: int
    resample_on_episode_end: bool

    def resample_weights(self, indices: list[int] | None = None) -> None: ...


def install_callbacks(
    model: BaseAlgorithm, own_callbacks: list[BaseCallback], callback: MaybeCallback, progress_bar: bool = False
) -> BaseCallback:
    """
    SB3's ``_init_callback`` with the algorithm's callbacks ahead of the user's: first the non-finite data check
    (:class:`~sb3_bdqn.common.finite_data.FiniteDataCallback`), then ``own_callbacks``, then ``callback``, then the
    progress bar.
    """
    if isinstance(callback, list):
        callback = CallbackList(callback)
    if not isinstance(callback, BaseCallback):
        callback = ConvertCallback(callback)
    callbacks = [FiniteDataCallback(), *own_callbacks, callback]
    if progress_bar:
        callbacks.append(ProgressBarCallback())
    combined = CallbackList(callbacks)
    combined.init_callback(model)
    return combined


def crossed_multiple(num_timesteps: int, n_envs: int, period: int) -> bool:
    """Whether the last ``env.step()`` (``n_envs`` transitions) reached or passed a multiple of ``period``."""
    return num_timesteps // period > (num_timesteps - n_envs) // period


def crossed_step(num_timesteps: int, n_envs: int, step: int) -> bool:
    """Whether the last ``env.step()`` (``n_envs`` transitions) reached or passed ``step``."""
    return num_timesteps - n_envs < step <= num_timesteps


class PosteriorUpdateCallback(BaseCallback):
    """
    Recompute the BLR posterior every ``model.posterior_update_interval`` steps (T_bayes, Algorithm 1 line 18-19),
    and at the warm-up steps of ``model.posterior_warmup_steps()``: then ``W_target`` becomes the posterior mean
    and the Thompson weights are redrawn.

    A crossing of the period marks the update as pending on the model (so a checkpoint taken in between keeps
    it) and the update runs at the end of that rollout, after the step's target-network update: the order of
    Algorithm 1 (line 15-16 before line 18-19), at most ``train_freq`` steps later and before any gradient step.
    """

    model: PosteriorModel  # type: ignore[assignment]

    def _init_callback(self) -> None:
        self.warmup_steps = self.model.posterior_warmup_steps()

    def _on_step(self) -> bool:
        model, n_envs = self.model, self.model.n_envs
        if crossed_multiple(self.num_timesteps, n_envs, model.posterior_update_interval) or any(
            crossed_step(self.num_timesteps, n_envs, step) for step in self.warmup_steps
        ):
            model.posterior_update_pending = True
        return True

    def _on_rollout_end(self) -> None:
        if self.model.posterior_update_pending:
            self.model.update_posterior()


class ThompsonSamplingCallback(BaseCallback):
    """
    Redraw the Thompson weights ``W ~ N(W_target, Cov)`` every ``model.sample_interval`` steps
    (T_sample, Algorithm 1 line 6-7), and, when ``model.resample_on_episode_end`` is set, also redraw the
    weights of each environment whose episode just ended.
    """

    model: ThompsonModel  # type: ignore[assignment]

    def _on_step(self) -> bool:
        model = self.model
        if crossed_multiple(self.num_timesteps, model.n_envs, model.sample_interval):
            model.resample_weights()
        elif model.resample_on_episode_end:
            ended = np.flatnonzero(self.locals["dones"])
            if ended.size > 0:
                model.resample_weights(indices=ended.tolist())
        return True
