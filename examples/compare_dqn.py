"""
Train BDQN and SB3's DQN on CartPole-v1 with the same seeds and budget, then print each run's evaluation return and,
per algorithm, the median and range over the seeds.

    python examples/compare_dqn.py                    # BDQN and DQN, seeds 0 1 2 (what `make demo` runs)
    python examples/compare_dqn.py --algos bdqn --seeds 0  # BDQN only, one seed
    python examples/compare_dqn.py --save models/     # also save models/bdqn_seed0.zip, models/dqn_seed0.zip, ...
    python examples/compare_dqn.py --load models/     # evaluate saved models only (no training)

Settings: the CartPole-v1 presets of ``hyperparams/bdqn.yml`` (BDQN) and rl-zoo3's ``hyperparams/dqn.yml``
(DQN), both trained for BDQN's budget; ``tests/test_examples.py`` checks that they stay equal to the yml files.
The evaluation is the zoo's protocol: deterministic (BDQN: greedy on the posterior mean; DQN: greedy on its
Q-values) on an evaluation environment seeded with the run's seed.

What is reproducible: a run is seeded, so the same seed prints the same returns on the same machine (CPU type,
torch build, thread count). On another CPU type torch and MKL pick other kernels (AVX2 or AVX-512, per vendor): the
float32 rounding differs, training diverges after a while and a seed's returns change. The median and range over
several seeds are what carries over; one seed's return does not.
"""

import argparse
import time
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_bdqn import BDQN

ENV_ID = "CartPole-v1"
N_TIMESTEPS = 100_000

BDQN_KWARGS = dict(
    policy_kwargs=dict(net_arch=[256, 256], optimizer_class=th.optim.Adam),
    learning_rate=1e-3,
    batch_size=64,
    buffer_size=100_000,
    learning_starts=1_000,
    gamma=0.99,
    train_freq=4,
    gradient_steps=1,
    target_update_interval=500,
    sample_interval=50,
    posterior_update_interval=5_000,
    posterior_batch_size=100_000,
    prior_variance=0.001,
    noise_variance=1.0,
    loss="huber",
    loss_weights="mean",
)

# rl-zoo3's DQN preset for CartPole-v1 (its n_timesteps, 5e4, is replaced by BDQN's budget)
DQN_KWARGS = dict(
    policy_kwargs=dict(net_arch=[256, 256]),
    learning_rate=2.3e-3,
    batch_size=64,
    buffer_size=100_000,
    learning_starts=1_000,
    gamma=0.99,
    target_update_interval=10,
    train_freq=256,
    gradient_steps=128,
    exploration_fraction=0.16,
    exploration_final_eps=0.04,
)

ALGOS: dict[str, tuple[type[BaseAlgorithm], dict]] = {"bdqn": (BDQN, BDQN_KWARGS), "dqn": (DQN, DQN_KWARGS)}


def evaluate(model: BaseAlgorithm, seed: int, n_episodes: int) -> tuple[float, float]:
    """Deterministic evaluation on a fresh environment seeded with ``seed`` (the zoo seeds its eval env the same way)."""
    env = make_vec_env(ENV_ID, n_envs=1, seed=seed)
    returns, _ = evaluate_policy(model, env, n_eval_episodes=n_episodes, deterministic=True, return_episode_rewards=True)
    env.close()
    return float(np.mean(returns)), float(np.std(returns))


def summary(name: str, means: list[float], seeds: list[int]) -> str:
    """One line: the median and range over the seeds of the per-seed mean evaluation returns."""
    return (
        f"{name:5s} {ENV_ID}: median evaluation return {np.median(means):6.1f} "
        f"[min {min(means):.1f}, max {max(means):.1f}] over seeds {' '.join(map(str, seeds))}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", choices=list(ALGOS), default=list(ALGOS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="training and evaluation seeds")
    parser.add_argument("--n-timesteps", type=int, default=N_TIMESTEPS)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--num-threads", type=int, default=1, help="torch threads (the zoo's --num-threads)")
    parser.add_argument("--save", type=Path, default=None, help="folder to save the trained models in")
    parser.add_argument(
        "--load",
        type=Path,
        default=None,
        help="evaluate the models saved in this folder (for --seeds, with their training seed), no training",
    )
    args = parser.parse_args()
    th.set_num_threads(args.num_threads)
    if args.save is not None:
        args.save.mkdir(parents=True, exist_ok=True)

    lines, summaries = [], []
    for name in args.algos:
        algo, kwargs = ALGOS[name]
        means = []
        for run_seed in args.seeds:
            if args.load is not None:
                model = algo.load(args.load / f"{name}_seed{run_seed}.zip", device="cpu")
            else:
                print(f"Training {algo.__name__} on {ENV_ID} for {args.n_timesteps} steps (seed {run_seed})", flush=True)
                model = algo("MlpPolicy", ENV_ID, seed=run_seed, device="cpu", **kwargs)
                start = time.perf_counter()
                model.learn(args.n_timesteps, progress_bar=True)
                print(f"{algo.__name__} trained in {time.perf_counter() - start:.0f} s", flush=True)
                if args.save is not None:
                    model.save(args.save / f"{name}_seed{run_seed}.zip")
            seed = run_seed if model.seed is None else model.seed  # a loaded model keeps its training seed
            mean, std = evaluate(model, seed, args.eval_episodes)
            means.append(mean)
            lines.append(
                f"{algo.__name__:5s} {ENV_ID}: evaluation return {mean:6.1f} +/- {std:5.1f} "
                f"over {args.eval_episodes} episodes (seed {seed}, {model.num_timesteps} steps)"
            )
        summaries.append(summary(algo.__name__, means, args.seeds))
    print("\n".join(lines + summaries))


if __name__ == "__main__":
    main()
