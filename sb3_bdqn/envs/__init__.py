"""
Environments shipped with ``sb3_bdqn``.

Importing this module registers ``DeepSea-v0`` with gymnasium, so that
``gymnasium.make("DeepSea-v0", size=20)`` works (also from rl-zoo3 with ``env_kwargs``).
"""

import gymnasium as gym

from sb3_bdqn.envs.deep_sea import BSUITE_MAPPING_SEED, DeepSea
from sb3_bdqn.envs.deep_sea_scoring import (
    BSUITE_FORGIVENESS,
    BSUITE_NUM_EPISODES,
    BSUITE_SOLVED_THRESHOLD,
    BSUITE_STOCHASTIC_MIN_EPISODE,
    BSUITE_STOCHASTIC_THRESHOLD,
    bad_episode_fraction,
    beats_dithering,
    bsuite_solve_rule,
    deep_sea_score,
    episodes_to_solve,
)

DEEP_SEA_ID = "DeepSea-v0"

# No ``max_episode_steps``: the episode length is ``size`` and the env terminates by itself.
if DEEP_SEA_ID not in gym.registry:
    gym.register(id=DEEP_SEA_ID, entry_point="sb3_bdqn.envs.deep_sea:DeepSea")

__all__ = [
    "BSUITE_FORGIVENESS",
    "BSUITE_MAPPING_SEED",
    "BSUITE_NUM_EPISODES",
    "BSUITE_SOLVED_THRESHOLD",
    "BSUITE_STOCHASTIC_MIN_EPISODE",
    "BSUITE_STOCHASTIC_THRESHOLD",
    "DEEP_SEA_ID",
    "DeepSea",
    "bad_episode_fraction",
    "beats_dithering",
    "bsuite_solve_rule",
    "deep_sea_score",
    "episodes_to_solve",
]
