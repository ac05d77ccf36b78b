"""Reusable pieces referenced from the project's hyperparameter files (``hyperparams/*.yml``).

The rl-zoo resolves ``env_wrapper`` entries by import path and ``eval()``s ``policy_kwargs`` strings inside
``rl_zoo3.exp_manager``; :func:`sb3_bdqn.zoo.register_algos` puts the ``sb3_bdqn`` package into that namespace,
so a yml can say ``policy_kwargs: "dict(features_extractor_class=sb3_bdqn.zoo_utils.MinAtarCNN)"``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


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


class MinAtarCNN(BaseFeaturesExtractor):
    """
    The network of the MinAtar paper (Young & Tian, 2019): one 3x3 convolution with 16 filters (stride 1),
    ReLU, then a fully connected layer of ``features_dim`` (128) units with ReLU.

    Used with ``net_arch=[]`` this gives exactly the paper's DQN (linear Q head on the 128 features);
    for BDQN the 128 features are the Bayesian linear regression's feature vector ``phi(x)``.

    :param observation_space: channel-first ``(C, H, W)`` Box (see :class:`MinAtarWrapper`)
    :param features_dim: size of the fully connected layer
    :param n_filters: number of convolution filters
    """

    def __init__(self, observation_space: spaces.Box, features_dim: int = 128, n_filters: int = 16) -> None:
        super().__init__(observation_space, features_dim)
        n_input_channels = observation_space.shape[0]
        self.cnn = nn.Sequential(
            nn.Conv2d(n_input_channels, n_filters, kernel_size=3, stride=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with th.no_grad():
            n_flatten = self.cnn(th.zeros((1, *observation_space.shape), dtype=th.float32)).shape[1]
        self.linear = nn.Sequential(nn.Linear(n_flatten, features_dim), nn.ReLU())

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.linear(self.cnn(observations.float()))
