"""
The cost of the non-finite data check (sb3_bdqn.common.finite_data) on the environment-step path, measured side by side.

Each round times the same number of environment steps with the check and without it (the check's callback replaced by
one that does nothing), alternating, on models that act but do not train (``gradient_steps=0``: the step path alone,
where the check's share is largest), and on one that also trains. BDQN's posterior refreshes are switched off in all
cases (they would land in one variant's timing). Prints the per-round ratios and their median for each case.

    python benchmarks/finite_check_overhead.py                      # every case, 7 rounds of 2,000 steps
    python benchmarks/finite_check_overhead.py --rounds 3 --steps 500 --cases cartpole-bdqn
"""

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any
from unittest import mock

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env

from sb3_bdqn import BDQN, DDQN, SU
from sb3_bdqn.common import callbacks
from sb3_bdqn.common.finite_data import FiniteDataCallback


class FloatImageEnv(gym.Env):
    """84x84x4 float32 observations (the largest float observation a Nature CNN takes): the check's worst case."""

    observation_space = spaces.Box(0.0, 1.0, (4, 84, 84), np.float32)
    action_space = spaces.Discrete(4)

    def __init__(self) -> None:
        self._obs = np.random.default_rng(0).random((4, 84, 84), dtype=np.float32)
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        self._t = 0
        return self._obs, {}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        self._t += 1
        return self._obs, 0.0, False, self._t >= 200, {}


class Unchecked(FiniteDataCallback):
    """The check's place in the callback list, doing nothing."""

    def _on_training_start(self) -> None:
        pass

    def _on_step(self) -> bool:
        return True


ACTING_ONLY: dict[str, Any] = dict(learning_starts=0, gradient_steps=0, buffer_size=10_000)
CASES: dict[str, Callable[[], BaseAlgorithm]] = {
    "cartpole-bdqn": lambda: BDQN("MlpPolicy", "CartPole-v1", **ACTING_ONLY),
    "cartpole-su": lambda: SU("MlpPolicy", "CartPole-v1", **ACTING_ONLY),
    "cartpole-ddqn": lambda: DDQN("MlpPolicy", "CartPole-v1", **ACTING_ONLY),
    # with SB3 DQN's schedule: a gradient step of batch 32 every 4 environment steps
    "cartpole-bdqn-training": lambda: BDQN("MlpPolicy", "CartPole-v1", learning_starts=0, buffer_size=10_000),
    "cartpole-8-envs-bdqn": lambda: BDQN("MlpPolicy", make_vec_env("CartPole-v1", n_envs=8), **ACTING_ONLY),
    "float-image-bdqn": lambda: BDQN(
        "CnnPolicy", FloatImageEnv(), policy_kwargs=dict(normalize_images=False), **{**ACTING_ONLY, "buffer_size": 2_000}
    ),
}


def timed_learn(model: BaseAlgorithm, steps: int, checked: bool) -> float:
    """Seconds per environment step of ``model.learn(steps)``, with or without the check."""
    patch = mock.patch.object(callbacks, "FiniteDataCallback", FiniteDataCallback if checked else Unchecked)
    with patch:
        start = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        elapsed = time.perf_counter() - start
    return elapsed / steps


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", nargs="+", choices=sorted(CASES), default=list(CASES))
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--steps", type=int, default=2_000, help="environment steps per timing")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    print(f"torch {th.__version__}, 1 thread; {args.rounds} rounds of {args.steps} steps per case, order alternating")
    print("| case | step with check (us) | without (us) | ratio per round | median ratio |")
    print("|---|---|---|---|---|")
    for name in args.cases:
        model = CASES[name]()
        if isinstance(model, BDQN):
            model.update_posterior = lambda: None  # type: ignore[method-assign]  # the step path only
        model.learn(200)  # warm-up: allocations
        ratios, with_check, without = [], [], []
        for round_index in range(args.rounds):
            order = (True, False) if round_index % 2 == 0 else (False, True)
            times = {checked: timed_learn(model, args.steps, checked) for checked in order}
            with_check.append(times[True])
            without.append(times[False])
            ratios.append(times[True] / times[False])
        print(
            f"| {name} | {1e6 * statistics.median(with_check):.1f} | {1e6 * statistics.median(without):.1f} | "
            f"{', '.join(f'{ratio:.3f}' for ratio in ratios)} | **{statistics.median(ratios):.3f}** |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
