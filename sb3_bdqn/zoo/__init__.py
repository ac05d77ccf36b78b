"""
rl-zoo3 integration: the zoo's own ``train`` / ``enjoy`` / ``record_video`` with ``bdqn``, ``su`` and ``ddqn``
registered (:mod:`~sb3_bdqn.zoo.registration`), their Optuna samplers (:mod:`~sb3_bdqn.zoo.hyperparams_opt`),
pausing and resuming runs (:mod:`~sb3_bdqn.zoo.resume`) and the seeds-by-envs sweep harness
(:mod:`~sb3_bdqn.zoo.benchmark`).

``rl_zoo3`` is imported lazily: importing this package does not need it.
"""

from sb3_bdqn.zoo.enjoy import enjoy_main, record_video_main
from sb3_bdqn.zoo.registration import (
    PROJECT_ALGOS,
    THOMPSON_ALGOS,
    default_conf_file,
    hyperparams_file,
    is_atari,
    preset_section,
    register_algos,
    register_envs,
)
from sb3_bdqn.zoo.train import train_main

__all__ = [
    "PROJECT_ALGOS",
    "THOMPSON_ALGOS",
    "default_conf_file",
    "enjoy_main",
    "hyperparams_file",
    "is_atari",
    "preset_section",
    "record_video_main",
    "register_algos",
    "register_envs",
    "train_main",
]
