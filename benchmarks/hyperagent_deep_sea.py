"""
HyperAgent's own Deep Sea agent (github.com/szrlee/HyperAgent, ``hyperagent/scripts/hyperagent/run_deepsea.py``,
its defaults) through bsuite's solve rule: its training episodes are logged (bad = a "left" on the diagonal), and the
run stops at the first listed episode whose running bad fraction is under the threshold. Run by
``benchmarks/deep_sea_peers.py`` in HyperAgent's own venv (``HYPERAGENT_PYTHON``), with its source tree at
``HYPERAGENT_SRC``; prints one JSON line. Self-contained: that venv has neither this package nor gymnasium.

Its Deep Sea copy is bsuite's (same action mapping for a mapping seed); its script ties the mapping seed to the agent
seed, which this adapter overrides with ``--mapping-seed``. Its greedy test per epoch is cut to one episode (its
number does not enter bsuite's rule).
"""

import argparse
import json
import math
import os
import sys
import tempfile
import time
from typing import Any

import gym


class SolvedOrOutOfBudget(Exception):
    pass


class EpisodeLog(gym.Wrapper):
    """Counts bad training episodes and stops the run by bsuite's rule (or at the episode budget)."""

    def __init__(self, env: gym.Env, logged: set[int], threshold: float, min_episode: int, budget: int) -> None:
        super().__init__(env)
        self.logged, self.threshold, self.min_episode, self.budget = logged, threshold, min_episode, budget
        self.episodes = self.bad_episodes = self.steps = 0
        self.bad = False
        self.solved_at: int | None = None

    def reset(self, **kwargs: Any) -> Any:
        self.bad = False
        return self.env.reset(**kwargs)

    def step(self, action: int) -> Any:
        deep_sea = self.env.unwrapped
        row, column = deep_sea._row, deep_sea._column
        if action != deep_sea._action_mapping[row, column] and row == column:
            self.bad = True
        observation, reward, done, info = self.env.step(action)
        self.steps += 1
        if done:
            self.episodes += 1
            self.bad_episodes += int(self.bad)
            fraction = self.bad_episodes / self.episodes
            if self.episodes >= self.min_episode and self.episodes in self.logged and fraction < self.threshold:
                self.solved_at = self.episodes
                raise SolvedOrOutOfBudget
            if self.episodes >= self.budget:
                raise SolvedOrOutOfBudget
        return observation, reward, done, info


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, required=True)
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--mapping-seed", type=int, required=True)
    parser.add_argument("--episodes", type=int, required=True)
    parser.add_argument("--threshold", type=float, required=True)
    parser.add_argument("--min-episode", type=int, required=True)
    parser.add_argument("--logged", required=True, help="comma-separated episodes at which bsuite looks")
    args = parser.parse_args()
    sys.path.insert(0, os.environ["HYPERAGENT_SRC"])
    import torch
    from hyperagent.env.worker import dummy
    from hyperagent.scripts.hyperagent import run_deepsea

    torch.set_num_threads(1)
    # gym >= 0.23 no longer forwards private attributes through its wrappers
    dummy.DummyEnvWorker.__getattr__ = lambda self, key: getattr(self.env.unwrapped, key)  # type: ignore[method-assign]
    logged = {int(episode) for episode in args.logged.split(",")}
    training_env: list[EpisodeLog] = []
    make_env = run_deepsea.make_env

    def logged_make_env(env_name: str, max_step: int | None = None, env_config: dict | None = None) -> gym.Env:
        env = make_env(env_name, max_step, {**(env_config or {}), "mapping_seed": args.mapping_seed})
        if training_env:  # the script makes its training env first, then its test envs
            return env
        training_env.append(EpisodeLog(env, logged, args.threshold, args.min_episode, args.episodes))
        return training_env[0]

    run_deepsea.make_env = logged_make_env
    sys.argv = [sys.argv[0]]
    settings = run_deepsea.get_args()
    settings.size, settings.seed, settings.device = args.size, args.seed, "cpu"
    settings.epoch = math.ceil(args.episodes * args.size / settings.step_per_epoch) + 1
    settings.test_num, settings.episode_per_test = 1, 1
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as logdir:
        settings.logdir = logdir
        try:
            run_deepsea.main(settings)
        except SolvedOrOutOfBudget:
            pass
    log = training_env[0]
    seconds = time.perf_counter() - start
    print(json.dumps(dict(solved_at=log.solved_at, episodes=log.episodes, steps=log.steps, wall_clock_s=seconds)))


if __name__ == "__main__":
    main()
