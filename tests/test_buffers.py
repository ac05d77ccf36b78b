"""TruncationAwareReplayBuffer: memory-optimised storage without false terminals or wrong next states at truncations."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.env_util import make_vec_env

from sb3_bdqn.common.buffers import TruncationAwareReplayBuffer

LIMIT = 6


class CounterEnv(gym.Env):
    """Observation = steps since reset, so a transition's true next observation is obs + 1. Action 1 at step 3
    terminates; otherwise the TimeLimit of ``LIMIT`` steps truncates."""

    observation_space = spaces.Box(0, 100, shape=(1,), dtype=np.float32)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([0.0], dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        terminated = bool(action == 1 and self.t == 3)
        return np.array([self.t], dtype=np.float32), 0.0, terminated, False, {}


def collect(n_envs: int, **buffer) -> ReplayBuffer:
    """Fill a replay buffer through SB3's own rollout code (DQN acting randomly before ``learning_starts``)."""
    env = make_vec_env(lambda: gym.wrappers.TimeLimit(CounterEnv(), LIMIT), n_envs=n_envs, seed=0)
    model = DQN("MlpPolicy", env, buffer_size=1000, learning_starts=10**6, optimize_memory_usage=True, seed=0, **buffer)
    model.learn(300)
    return model.replay_buffer


def check_samples(buffer: ReplayBuffer, n: int = 4000) -> None:
    """Every sampled transition is right: a true terminal (only action 1 at step 3 terminates) or a continuing
    transition whose next observation is obs + 1 (not the reset observation that overwrote it)."""
    samples = buffer.sample(n)
    obs, next_obs = samples.observations[:, 0].numpy(), samples.next_observations[:, 0].numpy()
    actions, dones = samples.actions[:, 0].numpy(), samples.dones[:, 0].numpy()
    terminal = dones == 1
    assert ((obs[terminal] == 2) & (actions[terminal] == 1)).all()  # no false terminal
    assert (next_obs[~terminal] == obs[~terminal] + 1).all()  # no wrong next state
    assert 0 < terminal.mean() < 1  # terminations are kept (sampled as terminal)


@pytest.mark.parametrize("n_envs", [1, 2])
def test_truncations_are_never_sampled(n_envs: int) -> None:
    buffer = collect(n_envs, replay_buffer_class=TruncationAwareReplayBuffer)
    assert isinstance(buffer, TruncationAwareReplayBuffer) and buffer.skip_truncated
    assert buffer.timeouts.sum() > 10  # the rollout did hit the time limit
    check_samples(buffer)
    # the explicit fallback draws from the same set
    buffer.max_redraws = 0
    check_samples(buffer)


def test_old_atari_setting_made_false_terminals() -> None:
    # What the Atari preset used before: SB3's buffer with handle_timeout_termination=False. Same rollout, and
    # truncated transitions come back as terminal: the test env does exercise the problem.
    buffer = collect(1, replay_buffer_kwargs=dict(handle_timeout_termination=False))
    with pytest.raises(AssertionError):
        check_samples(buffer)
    samples = buffer.sample(4000)
    last_step = samples.observations[:, 0] == LIMIT - 1
    assert last_step.any() and (samples.dones[last_step, 0] == 1).all()  # every truncation became terminal


def test_without_memory_optimisation_it_is_sb3s_buffer() -> None:
    space = spaces.Box(0, 1, shape=(1,))
    buffer = TruncationAwareReplayBuffer(10, space, spaces.Discrete(2))
    assert not buffer.skip_truncated and buffer.handle_timeout_termination  # SB3's timeout handling
    buffer = TruncationAwareReplayBuffer(10, space, spaces.Discrete(2), optimize_memory_usage=True)
    assert buffer.skip_truncated and not buffer.handle_timeout_termination


def test_only_truncations_raise_a_clear_error() -> None:
    space = spaces.Box(0, 10, shape=(1,))
    buffer = TruncationAwareReplayBuffer(10, space, spaces.Discrete(2), optimize_memory_usage=True)
    for t in range(3):
        obs, info = np.array([[t]], dtype=np.float32), {"TimeLimit.truncated": True}
        buffer.add(obs, obs + 1, np.array([0]), np.array([0.0]), np.array([1.0]), [info])
    with pytest.raises(ValueError, match="every stored transition was truncated"):
        buffer.sample(4)
