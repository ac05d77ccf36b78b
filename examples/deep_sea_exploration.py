"""
Deep exploration on Deep Sea: Successor Uncertainties (SU), BDQN and SB3's DQN, same seed, same number of episodes.

    python examples/deep_sea_exploration.py                       # N = 10, 2000 episodes per algorithm (minutes)
    python examples/deep_sea_exploration.py --size 14 --episodes 3000 --algos su dqn

Deep Sea (bsuite's, ``gymnasium.make("DeepSea-v0", size=N)``) is an ``N x N`` grid where the agent falls one row
per step and chooses "left" or "right" (a random mapping per cell). Only "right" at every one of the ``N`` steps
reaches the treasure (+1), and each "right" costs ``0.01 / N``: a random or epsilon-greedy agent finds the
treasure once in ``2 ** N`` episodes, an agent that explores deeply (Thompson sampling of a posterior over Q)
finds it and then keeps finding it.

For each algorithm the script prints the treasures found (episodes that ended with the treasure reward), the
episode of the first treasure and bsuite's solve time (the first episode at which fewer than 90% of the episodes
so far were "bad", :func:`sb3_bdqn.envs.episodes_to_solve`).

Settings: the ``DeepSea-v0`` presets of ``hyperparams/su.yml`` (the authors' tabular settings), of
``hyperparams/bdqn.yml`` and, for DQN, of the comparison harness (``benchmarks/hyperparams/dqn.yml``: the same
torso, replay and target settings as BDQN with the zoo's epsilon-greedy schedule); ``tests/test_examples.py``
checks that they stay equal to the yml files. One seed is an anecdote: the sweep harness
(``python -m sb3_bdqn.zoo.benchmark``) runs several and reports bsuite's score.
"""

import argparse
import copy
import time
from typing import Any

import gymnasium as gym
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback

import sb3_bdqn.envs  # noqa: F401  (registers DeepSea-v0)
from sb3_bdqn import BDQN, SU
from sb3_bdqn.envs import episodes_to_solve
from sb3_bdqn.su import SU_DEEP_SEA_KWARGS

ENV_ID = "DeepSea-v0"

# The authors' tabular Deep Sea settings (one-hot state, d = 20, 40 Adam steps per episode, gamma 1, one Thompson draw
# per episode), also the DeepSea-v0 preset of hyperparams/su.yml
SU_KWARGS: dict[str, Any] = copy.deepcopy(SU_DEEP_SEA_KWARGS)

# hyperparams/bdqn.yml, DeepSea-v0: one Thompson draw of W per episode, a posterior refresh every 100 steps
BDQN_KWARGS: dict[str, Any] = dict(
    policy_kwargs=dict(net_arch=[64, 64], optimizer_class=th.optim.Adam),
    learning_rate=1e-3,
    batch_size=64,
    buffer_size=100_000,
    learning_starts=1_000,
    gamma=0.99,
    train_freq=4,
    gradient_steps=1,
    target_update_interval=500,
    sample_interval=1_000_000_000,
    resample_on_episode_end=True,
    posterior_update_interval=100,
    posterior_batch_size=10_000,
    prior_variance=1.0,
    noise_variance=1.0,
    covariance_scale=1.0,
    loss_weights="mean",
    loss="huber",
)

# benchmarks/hyperparams/dqn.yml, DeepSea-v0: BDQN's torso, replay and target settings, epsilon 1 -> 0.05 over 10%
DQN_KWARGS: dict[str, Any] = dict(
    policy_kwargs=dict(net_arch=[64, 64]),
    learning_rate=1e-3,
    batch_size=64,
    buffer_size=100_000,
    learning_starts=1_000,
    gamma=0.99,
    train_freq=4,
    gradient_steps=1,
    target_update_interval=500,
    exploration_initial_eps=1.0,
    exploration_final_eps=0.05,
    exploration_fraction=0.1,
)

ALGOS: dict[str, tuple[type[BaseAlgorithm], dict[str, Any]]] = {
    "su": (SU, SU_KWARGS),
    "bdqn": (BDQN, BDQN_KWARGS),
    "dqn": (DQN, DQN_KWARGS),
}


class EpisodeLog(BaseCallback):
    """Records, for every finished episode, whether it found the treasure and whether bsuite counts it as bad."""

    def __init__(self) -> None:
        super().__init__()
        self.treasures: list[int] = []
        self.bad_episodes: list[int] = []

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
            if done:
                self.treasures.append(int(info["treasure"]))
                self.bad_episodes.append(int(info["bad_episode"]))
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", choices=list(ALGOS), default=list(ALGOS))
    parser.add_argument("--size", type=int, default=10, help="N: the grid side and the episode length")
    parser.add_argument("--episodes", type=int, default=2000, help="training episodes per algorithm")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="cpu", help="'cpu' (fastest for these small networks), 'cuda' or 'auto'")
    args = parser.parse_args()
    th.set_num_threads(1)

    lines = []
    for name in args.algos:
        algo, kwargs = ALGOS[name]
        env = gym.make(ENV_ID, size=args.size)
        model = algo("MlpPolicy", env, seed=args.seed, device=args.device, **kwargs)
        log = EpisodeLog()
        print(f"Training {algo.__name__} on {ENV_ID} (N = {args.size}) for {args.episodes} episodes", flush=True)
        start = time.perf_counter()
        # Every episode lasts exactly N steps
        model.learn(total_timesteps=args.episodes * args.size, callback=log)
        seconds = time.perf_counter() - start
        env.close()

        found = sum(log.treasures)
        first = log.treasures.index(1) + 1 if found else None
        solved = episodes_to_solve(log.bad_episodes)
        lines.append(
            f"{algo.__name__:4s} N = {args.size}: {found:4d} treasures in {len(log.treasures)} episodes, "
            f"first at episode {first if first is not None else '-'}, "
            f"bsuite solve episode {solved if solved is not None else '-'} ({seconds:.0f} s)"
        )
    print(f"Random play finds the treasure once in 2^{args.size} = {2**args.size} episodes on average.")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
