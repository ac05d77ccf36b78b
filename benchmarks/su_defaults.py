"""
SU and SB3's DQN with their constructor defaults on one task, seed by seed, side by side: evaluation return and
environment steps per second of each run, the per-seed SU/DQN ratio of steps/s, and the median of each.

    python benchmarks/su_defaults.py --n-timesteps 30000 --seeds 0 1 2
    python benchmarks/su_defaults.py --algos su --seeds 100 101 --su-kwargs "dict(policy_noise_scale=0.1)"
    python benchmarks/su_defaults.py --speed-rounds 6 --n-timesteps 4000   # steps/s only: alternating short runs

Each seed trains SU, then DQN, one after the other in this process (one torch thread), so both see the same machine
load; the steps/s ratio is taken per seed. ``--speed-rounds`` measures steps/s only, from short runs of SU and DQN
that alternate (seed = round), so that a changing machine load affects both alike; no evaluation.
The evaluation is deterministic (SU: greedy on ``psi^T w``; DQN: greedy on
its Q-values) over ``--eval-episodes`` episodes of an evaluation environment seeded with the run's seed.
"""

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_bdqn import SU

ALGOS: dict[str, type[BaseAlgorithm]] = {"su": SU, "dqn": DQN}


def run(name: str, env_id: str, seed: int, n_timesteps: int, eval_episodes: int, kwargs: dict[str, Any]) -> dict:
    """Train one model with its defaults (plus ``kwargs``), then evaluate it; returns the run's figures."""
    model = ALGOS[name]("MlpPolicy", make_vec_env(env_id, n_envs=1, seed=seed), seed=seed, device="cpu", **kwargs)
    start = time.perf_counter()
    model.learn(n_timesteps)
    seconds = time.perf_counter() - start
    eval_env = make_vec_env(env_id, n_envs=1, seed=seed)
    returns, _ = evaluate_policy(
        model, eval_env, n_eval_episodes=eval_episodes, deterministic=True, return_episode_rewards=True
    )
    training = [info["r"] for info in model.ep_info_buffer or []][-20:]
    return dict(
        algo=name,
        seed=seed,
        eval_return=float(np.mean(returns)),
        train_return_last20=float(np.mean(training)) if training else float("nan"),
        steps_per_s=n_timesteps / seconds,
    )


def measure_speed(env_id: str, rounds: int, n_timesteps: int, su_kwargs: dict[str, Any]) -> None:
    """Steps/s of SU and DQN (defaults) in alternating short runs, and the SU/DQN ratio of each pair."""
    ratios = []
    for seed in range(rounds):
        speeds = {}
        for name in ("su", "dqn"):
            model = ALGOS[name](
                "MlpPolicy",
                make_vec_env(env_id, n_envs=1, seed=seed),
                seed=seed,
                device="cpu",
                **(su_kwargs if name == "su" else {}),
            )
            start = time.perf_counter()
            model.learn(n_timesteps)
            speeds[name] = n_timesteps / (time.perf_counter() - start)
        ratios.append(speeds["su"] / speeds["dqn"])
        print(f"round {seed}: SU {speeds['su']:.0f}, DQN {speeds['dqn']:.0f} steps/s, ratio {ratios[-1]:.2f}", flush=True)
    spread = f"[min {min(ratios):.2f}, max {max(ratios):.2f}]"
    print(f"SU / DQN steps/s on {env_id}, {n_timesteps}-step runs: median {np.median(ratios):.2f} {spread}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--algos", nargs="+", choices=list(ALGOS), default=list(ALGOS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--n-timesteps", type=int, default=30_000)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--su-kwargs", default="dict()", help="SU arguments over its defaults, a Python dict literal")
    parser.add_argument("--out", type=Path, default=None, help="append one JSON line per run to this file")
    parser.add_argument("--speed-rounds", type=int, default=0, help="only measure steps/s, over this many SU/DQN pairs")
    args = parser.parse_args()
    th.set_num_threads(1)
    su_kwargs = eval(args.su_kwargs, {"dict": dict})
    if args.speed_rounds > 0:
        measure_speed(args.env, args.speed_rounds, args.n_timesteps, su_kwargs)
        return
    results = []
    for seed in args.seeds:
        for name in args.algos:
            result = run(name, args.env, seed, args.n_timesteps, args.eval_episodes, su_kwargs if name == "su" else {})
            result.update(env=args.env, n_timesteps=args.n_timesteps, kwargs=args.su_kwargs if name == "su" else "dict()")
            results.append(result)
            print(
                f"{name:4s} seed {seed}: evaluation {result['eval_return']:6.1f}, last 20 training episodes "
                f"{result['train_return_last20']:6.1f}, {result['steps_per_s']:6.0f} steps/s",
                flush=True,
            )
            if args.out is not None:
                with args.out.open("a") as file:
                    file.write(json.dumps(result) + "\n")
    for name in args.algos:
        evals = [r["eval_return"] for r in results if r["algo"] == name]
        speeds = [r["steps_per_s"] for r in results if r["algo"] == name]
        print(
            f"{name:4s} {args.env} {args.n_timesteps} steps: evaluation median {np.median(evals):.1f} "
            f"[min {min(evals):.1f}, max {max(evals):.1f}] over seeds {args.seeds}; steps/s median {np.median(speeds):.0f}"
        )
    if set(args.algos) == {"su", "dqn"}:
        ratios = [
            next(r for r in results if r["algo"] == "su" and r["seed"] == seed)["steps_per_s"]
            / next(r for r in results if r["algo"] == "dqn" and r["seed"] == seed)["steps_per_s"]
            for seed in args.seeds
        ]
        print(f"SU / DQN steps/s per seed: {', '.join(f'{ratio:.2f}' for ratio in ratios)} (median {np.median(ratios):.2f})")


if __name__ == "__main__":
    main()
