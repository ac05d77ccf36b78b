"""Gymnasium wrappers for the environments of the project's presets."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class MinAtarWrapper(gym.ObservationWrapper):
    """
    Convert MinAtar's ``(10, 10, C)`` boolean observations to ``(C, 10, 10)`` ``uint8`` arrays in ``{0, 1}``.

    SB3 treats a ``Box`` as an image only when it is ``uint8`` with bounds ``[0, 255]``; this box has bounds ``[0, 1]``,
    so SB3 neither transposes it (``VecTransposeImage``) nor divides it by 255: ``preprocess_obs`` only casts it
    to float, which is what the MinAtar networks expect. Storing ``uint8`` keeps the replay buffer 4x smaller than
    ``float32`` would.

    :param env: a MinAtar gymnasium environment (``MinAtar/<Game>-v1``)
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        old_space = env.observation_space
        assert isinstance(old_space, spaces.Box) and len(old_space.shape) == 3, (
            f"MinAtarWrapper expects a (H, W, C) Box observation space, got {old_space}"
        )
        height, width, n_channels = old_space.shape
        self.observation_space = spaces.Box(low=0, high=1, shape=(n_channels, height, width), dtype=np.uint8)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.transpose(observation, (2, 0, 1)), dtype=np.uint8)
