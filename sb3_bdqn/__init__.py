"""Bayesian Deep Q-Networks (BDQN), Successor Uncertainties (SU) and Double DQN for Stable-Baselines3."""

from sb3_bdqn import envs  # noqa: F401  (registers DeepSea-v0)
from sb3_bdqn._legacy import alias_legacy_modules
from sb3_bdqn.bdqn import BDQN
from sb3_bdqn.common.save_util import load
from sb3_bdqn.ddqn import DDQN
from sb3_bdqn.su import SU
from sb3_bdqn.version import __version__

alias_legacy_modules()

__all__ = ["BDQN", "DDQN", "SU", "__version__", "load"]
