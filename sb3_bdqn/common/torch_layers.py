"""Features extractors for the project's presets (``policy_kwargs`` in ``hyperparams/*.yml``)."""

from __future__ import annotations

import torch as th
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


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
