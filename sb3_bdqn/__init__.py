"""Bayesian Deep Q-Networks (BDQN) for Stable-Baselines3."""

from sb3_bdqn import envs  # noqa: F401  (registers DeepSea-v0)
from sb3_bdqn.bdqn import BDQN
from sb3_bdqn.callbacks import PosteriorUpdateCallback, ThompsonSamplingCallback
from sb3_bdqn.policies import BDQNPolicy, CnnPolicy, MlpPolicy, MultiInputPolicy
from sb3_bdqn.su import SU
from sb3_bdqn.version import __version__

__all__ = [
    "BDQN",
    "SU",
    "BDQNPolicy",
    "CnnPolicy",
    "MlpPolicy",
    "MultiInputPolicy",
    "PosteriorUpdateCallback",
    "ThompsonSamplingCallback",
    "__version__",
]
