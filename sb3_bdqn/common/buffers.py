"""A memory-optimised replay buffer that handles time-limit truncations (SB3 cannot combine the two)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize


class TruncationAwareReplayBuffer(ReplayBuffer):
    """
    SB3's ``ReplayBuffer`` whose memory-optimised variant also handles time-limit truncations.

    With ``optimize_memory_usage=True``, SB3 keeps one observation array: the next observation of the transition
    at index ``i`` is the observation stored at ``i + 1``. After an episode ends, the environment resets, and the
    next ``add`` overwrites index ``i + 1`` with the first observation of the new episode: the stored "next
    observation" of an episode's last transition is the reset observation. That is harmless after a termination
    (the target is ``r`` alone), but a truncation (``TimeLimit.truncated``, e.g. ALE's 108k-frame limit) needs the
    true next observation to bootstrap from. SB3 therefore refuses ``optimize_memory_usage`` together with
    ``handle_timeout_termination`` (SB3 issue #934), and the usual workaround, ``handle_timeout_termination=False``,
    turns every truncation into a false terminal state.

    This buffer records which transitions were truncated and never samples them: no false terminal and no wrong
    next state, at the cost of one transition per truncated episode (on Atari at most one per 27,000 steps). The
    other transitions are sampled uniformly, as by SB3. Without ``optimize_memory_usage`` (or with
    ``handle_timeout_termination=False``) it is exactly SB3's ``ReplayBuffer``.

    Parameters are SB3's ``ReplayBuffer``'s; ``handle_timeout_termination=True`` (the default) is accepted together
    with ``optimize_memory_usage=True``.

    :param buffer_size: maximum number of transitions (over all environments)
    :param observation_space: observation space
    :param action_space: action space
    :param device: torch device of the sampled tensors
    :param n_envs: number of parallel environments
    :param optimize_memory_usage: store each observation once (next observation = the following entry)
    :param handle_timeout_termination: treat truncations as non-terminal (here: leave them out of the samples when
        memory is optimised)
    """

    #: Rejection rounds before :meth:`sample` falls back to an explicit list of the valid transitions
    max_redraws = 32

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
    ) -> None:
        # SB3 raises for the combination; this class records the truncations itself instead
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination and not optimize_memory_usage,
        )
        #: whether truncated transitions are left out of the samples (memory-optimised storage only)
        self.skip_truncated = optimize_memory_usage and handle_timeout_termination

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store a transition (SB3's ``add``), and whether each environment's episode was truncated."""
        if self.skip_truncated:
            # SB3's VecEnvs set TimeLimit.truncated = truncated and not terminated
            self.timeouts[self.pos] = np.array([info.get("TimeLimit.truncated", False) for info in infos])
        super().add(obs, next_obs, action, reward, done, infos)

    def _draw(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """Uniform (index, env) pairs over the entries SB3's memory-optimised sampler allows (never ``self.pos``)."""
        if self.full:
            # index `pos` holds the newest next observation, not the observation of its own transition
            batch_inds = (np.random.randint(1, self.buffer_size, size=n_samples) + self.pos) % self.buffer_size
        else:
            batch_inds = np.random.randint(0, self.pos, size=n_samples)
        return batch_inds, np.random.randint(0, self.n_envs, size=n_samples)

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> ReplayBufferSamples:
        """
        Sample ``batch_size`` transitions uniformly among the valid ones (truncated ones excluded when
        :attr:`skip_truncated`).

        :param batch_size: number of transitions
        :param env: VecNormalize to normalise observations and rewards with, as in SB3
        :return: the samples
        """
        if not self.skip_truncated:
            return super().sample(batch_size, env=env)
        batch_inds, env_inds = self._draw(batch_size)
        # Rejection sampling keeps SB3's uniform distribution over the remaining (index, env) pairs; truncations are
        # rare, so one round almost always suffices
        for _ in range(self.max_redraws):
            rejected = np.flatnonzero(self.timeouts[batch_inds, env_inds])
            if rejected.size == 0:
                break
            batch_inds[rejected], env_inds[rejected] = self._draw(rejected.size)
        else:
            batch_inds, env_inds = self._draw_from_valid(batch_size)
        return self._samples_at(batch_inds, env_inds, env)

    def _draw_from_valid(self, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
        """Uniform draw from an explicit list of the valid pairs (for buffers made almost only of truncations)."""
        candidates = np.arange(self.buffer_size) if self.full else np.arange(self.pos)
        if self.full:
            candidates = candidates[candidates != self.pos]
        inds, envs = np.nonzero(self.timeouts[candidates] == 0)
        if inds.size == 0:
            raise ValueError("the replay buffer holds no transition to sample: every stored transition was truncated")
        chosen = np.random.randint(0, inds.size, size=n_samples)
        return candidates[inds[chosen]], envs[chosen]

    def _samples_at(self, batch_inds: np.ndarray, env_inds: np.ndarray, env: VecNormalize | None) -> ReplayBufferSamples:
        """The transitions at ``(batch_inds, env_inds)``, memory-optimised layout (next obs = following entry)."""
        next_inds = (batch_inds + 1) % self.buffer_size
        data = (
            self._normalize_obs(self.observations[batch_inds, env_inds, :], env),
            self.actions[batch_inds, env_inds, :],
            self._normalize_obs(self.observations[next_inds, env_inds, :], env),
            # only terminations are left: every sampled done is a true terminal state
            self.dones[batch_inds, env_inds].reshape(-1, 1),
            self._normalize_reward(self.rewards[batch_inds, env_inds].reshape(-1, 1), env),
        )
        return ReplayBufferSamples(*(self.to_torch(array) for array in data))  # type: ignore[arg-type]
