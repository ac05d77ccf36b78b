"""
Train BDQN and SB3's DQN on the same task and print both evaluation scores.

    python examples/compare_dqn.py                  # BDQN and DQN on CartPole-v1, seed 0
    python examples/compare_dqn.py --algos bdqn     # BDQN only (the quickstart's main job)

The settings are the CartPole-v1 presets of ``hyperparams/bdqn.yml`` and rl-zoo3's ``dqn.yml``
(``tests/test_examples.py`` checks that they stay equal).
"""

import argparse
import time

import gymnasium as gym
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_bdqn import BDQN

ENV_ID = "CartPole-v1"
N_TIMESTEPS = 50_000

BDQN_KWARGS = dict(
    policy_kwargs=dict(net_arch=[256, 256], optimizer_class=th.optim.Adam),
    learning_rate=1e-3,
    batch_size=64,
    buffer_size=50_000,
    learning_starts=1_000,
    gamma=0.99,
    train_freq=4,
    gradient_steps=1,
    target_update_interval=500,
    sample_interval=50,
    posterior_update_interval=5_000,
    posterior_batch_size=5_000,
    prior_variance=0.001,
    noise_variance=1.0,
    loss="huber",
    loss_weights="mean",
)

# rl-zoo3's DQN preset for CartPole-v1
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", choices=["bdqn", "dqn"], default=["bdqn", "dqn"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-timesteps", type=int, default=N_TIMESTEPS)
    parser.add_argument("--eval-episodes", type=int, default=20)
    args = parser.parse_args()

    scores = {}
    for name in args.algos:
        algo, kwargs = (BDQN, BDQN_KWARGS) if name == "bdqn" else (DQN, DQN_KWARGS)
        model = algo("MlpPolicy", ENV_ID, seed=args.seed, **kwargs)  # type: ignore[arg-type]
        start = time.perf_counter()
        print(f"Training {algo.__name__} on {ENV_ID} for {args.n_timesteps} steps (seed {args.seed})")
        model.learn(args.n_timesteps, progress_bar=True)
        elapsed = time.perf_counter() - start
        # BDQN evaluates greedily on the posterior mean, DQN greedily on its Q-values
        mean, std = evaluate_policy(model, Monitor(gym.make(ENV_ID)), n_eval_episodes=args.eval_episodes)
        scores[algo.__name__] = (mean, std, elapsed)
    for name, (mean, std, elapsed) in scores.items():
        print(
            f"{name:5s} {ENV_ID}: evaluation return {mean:7.1f} +/- {std:5.1f} "
            f"over {args.eval_episodes} episodes ({elapsed:.0f} s)"
        )


if __name__ == "__main__":
    main()
