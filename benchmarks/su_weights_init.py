"""
SU's initial reward weights w, zero (the authors' tabular code) against Xavier-uniform (their Atari code), on small
Deep Sea sizes with the authors' tabular settings and briefly on CartPole-v1 with SU's defaults. One torch thread.

    python benchmarks/su_weights_init.py deepsea --sizes 10 14 --seeds 100 101 102 --episodes 1500
    python benchmarks/su_weights_init.py cartpole --seeds 100 101 102 --timesteps 20000

Deep Sea: bsuite's solve episode (running bad-episode fraction below 0.9 on a logged episode; None if not within
``--episodes``) and the treasures found. CartPole: mean return of 10 deterministic evaluation episodes after training.
Prints one JSON line per run, then a summary per setting.
"""

import argparse
import copy
import json
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_bdqn import SU
from sb3_bdqn.envs.deep_sea_scoring import episodes_to_solve
from sb3_bdqn.su.su import SU_DEEP_SEA_KWARGS

INITS = ("zero", "xavier")


class SolveLog(BaseCallback):
    """Records bad episodes and treasures; stops once bsuite's deterministic solve rule is met."""

    def __init__(self) -> None:
        super().__init__()
        self.bad: list[int] = []
        self.treasures = 0
        self.solved: int | None = None

    def _on_step(self) -> bool:
        for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
            if done:
                self.bad.append(int(info["bad_episode"]))
                self.treasures += int(info["treasure"])
                if self.solved is None:
                    self.solved = episodes_to_solve(self.bad, logged_only=True)
        return self.solved is None


def deep_sea_run(size: int, seed: int, episodes: int, init: str) -> dict[str, Any]:
    kwargs = copy.deepcopy(SU_DEEP_SEA_KWARGS)
    kwargs["policy_kwargs"]["reward_weights_init"] = init
    model = SU("MlpPolicy", gym.make("DeepSea-v0", size=size), seed=seed, **kwargs)
    log = SolveLog()
    start = time.perf_counter()
    model.learn(size * episodes, callback=log)
    return dict(
        task=f"DeepSea-{size}",
        init=init,
        seed=seed,
        solved_episode=log.solved,
        episodes=len(log.bad),
        treasures=log.treasures,
        wall_clock_s=round(time.perf_counter() - start, 1),
    )


def cartpole_run(seed: int, timesteps: int, init: str) -> dict[str, Any]:
    model = SU("MlpPolicy", "CartPole-v1", seed=seed, policy_kwargs=dict(reward_weights_init=init))
    start = time.perf_counter()
    model.learn(timesteps)
    wall_clock = time.perf_counter() - start
    eval_env = gym.make("CartPole-v1")
    eval_env.reset(seed=seed + 1000)
    returns, _ = evaluate_policy(model, eval_env, n_eval_episodes=10, deterministic=True, return_episode_rewards=True)
    mean, std = float(np.mean(returns)), float(np.std(returns))
    return dict(
        task="CartPole-v1",
        init=init,
        seed=seed,
        timesteps=timesteps,
        eval_return=round(mean, 1),
        eval_std=round(std, 1),
        wall_clock_s=round(wall_clock, 1),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("task", choices=["deepsea", "cartpole"])
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 14])
    parser.add_argument("--seeds", type=int, nargs="+", default=[100, 101, 102])
    parser.add_argument("--episodes", type=int, default=1500)
    parser.add_argument("--timesteps", type=int, default=20_000)
    parser.add_argument("--inits", nargs="+", choices=INITS, default=list(INITS))
    args = parser.parse_args()
    th.set_num_threads(1)
    results: list[dict[str, Any]] = []
    for seed in args.seeds:
        for init in args.inits:
            if args.task == "deepsea":
                runs = [deep_sea_run(size, seed, args.episodes, init) for size in args.sizes]
            else:
                runs = [cartpole_run(seed, args.timesteps, init)]
            for run in runs:
                print(json.dumps(run), flush=True)
            results.extend(runs)
    for task in dict.fromkeys(r["task"] for r in results):
        for init in args.inits:
            group = [r for r in results if r["task"] == task and r["init"] == init]
            if task == "CartPole-v1":
                returns = [r["eval_return"] for r in group]
                print(f"{task} {init}: eval return per seed {returns}, median {np.median(returns):.1f}")
            else:
                solved = [r["solved_episode"] for r in group]
                print(f"{task} {init}: solve episode per seed {solved}, treasures {[r['treasures'] for r in group]}")


if __name__ == "__main__":
    main()
