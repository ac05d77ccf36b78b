"""
Train, save, load and play a BDQN (or SU) agent on CartPole-v1: greedy on the posterior mean, then by Thompson sampling.

    python examples/save_load_enjoy.py                          # BDQN, 30k steps, saved to models/bdqn_CartPole-v1.zip
    python examples/save_load_enjoy.py --algo su --timesteps 50000 --save-dir /tmp/models

A saved zip holds the network weights, the posterior (BDQN: the BLR's posterior mean and precision of each action's
weights; SU: the precision of the posterior on the reward weights) and the current Thompson draw, so the loaded
agent computes the same Q-values; the replay buffer is not saved (``model.save_replay_buffer`` does that). Two ways to act:

- ``model.predict(obs, deterministic=True)``: greedy on the posterior mean (BDQN: ``W_mean^T phi(x)``; SU:
  ``psi^T w``), what evaluations use;
- ``model.predict(obs, deterministic=False)``: greedy on the current Thompson draw, as in training;
  ``model.resample_weights()`` draws a new one (here at each episode start).

Settings: the ``CartPole-v1`` presets of ``hyperparams/bdqn.yml`` / ``hyperparams/su.yml`` with a shorter budget
(the presets train for 1e5 / 5e4 steps); ``tests/test_examples.py`` checks that they stay equal to the yml files.
The same with the zoo, which saves to ``logs/<algo>/CartPole-v1_1/``::

    sb3-bdqn-train --algo bdqn --env CartPole-v1 -f logs/ -n 30000
    sb3-bdqn-enjoy --algo bdqn --env CartPole-v1 -f logs/ --action-mode mean       # posterior mean
    sb3-bdqn-enjoy --algo bdqn --env CartPole-v1 -f logs/ --action-mode thompson   # a new draw per episode
"""

import argparse
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_bdqn import BDQN, SU

ENV_ID = "CartPole-v1"

# hyperparams/bdqn.yml, CartPole-v1
BDQN_KWARGS: dict[str, Any] = dict(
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

# hyperparams/su.yml, CartPole-v1
SU_KWARGS: dict[str, Any] = dict(
    policy_kwargs=dict(
        net_arch=[256, 256], phi_net_arch=[], reward_features_dim=64, psi_init=None, normalize_reward_features=True
    ),
    learning_rate=1e-3,
    batch_size=64,
    buffer_size=50_000,
    learning_starts=1_000,
    gamma=0.99,
    train_freq=4,
    gradient_steps=1,
    target_update_interval=500,
    sample_interval=None,
    resample_on_episode_end=True,
    prior_variance=1.0,
    noise_variance=1.0,
    policy_noise_scale=0.01,
    n_policy_samples=100,
    max_grad_norm=10,
)

ALGOS: dict[str, tuple[type[BaseAlgorithm], dict[str, Any]]] = {"bdqn": (BDQN, BDQN_KWARGS), "su": (SU, SU_KWARGS)}


def q_values(model: BaseAlgorithm, observations: np.ndarray) -> np.ndarray:
    """Posterior-mean Q-values (what ``predict(deterministic=True)`` maximises), one row per observation."""
    obs_tensor, _ = model.policy.obs_to_tensor(observations)
    with th.no_grad():
        return model.policy.q_net(obs_tensor).cpu().numpy()  # type: ignore[operator]


def play_episode(model: BaseAlgorithm, seed: int, deterministic: bool) -> float:
    """One episode on a fresh env seeded with ``seed``; Thompson play (not ``deterministic``) starts with a new draw."""
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=seed)
    if not deterministic:
        model.resample_weights()  # type: ignore[attr-defined]
    episode_return, done = 0.0, False
    while not done:
        action, _ = model.predict(obs, deterministic=deterministic)
        obs, reward, terminated, truncated, _ = env.step(int(action))
        episode_return += float(reward)
        done = terminated or truncated
    env.close()
    return episode_return


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=list(ALGOS), default="bdqn")
    parser.add_argument("--timesteps", type=int, default=30_000, help="training steps")
    parser.add_argument("--episodes", type=int, default=3, help="episodes played in each action mode")
    parser.add_argument("--save-dir", type=Path, default=Path("models"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)

    algo, kwargs = ALGOS[args.algo]
    model = algo("MlpPolicy", ENV_ID, seed=args.seed, device="cpu", **kwargs)
    print(f"Training {algo.__name__} on {ENV_ID} for {args.timesteps} steps", flush=True)
    model.learn(total_timesteps=args.timesteps)

    # A few observations of one episode, to compare the Q-values before and after loading
    env = gym.make(ENV_ID)
    env.action_space.seed(args.seed)
    observations = [env.reset(seed=args.seed)[0]]
    for _ in range(4):
        observations.append(env.step(env.action_space.sample())[0])
    env.close()
    batch = np.stack(observations)
    before = q_values(model, batch)

    args.save_dir.mkdir(parents=True, exist_ok=True)
    path = args.save_dir / f"{args.algo}_{ENV_ID}.zip"
    model.save(path)
    del model
    # device="cpu": load on the CPU whatever device trained it (the default "auto" picks CUDA when present)
    model = algo.load(path, device="cpu")
    after = q_values(model, batch)
    print(f"Saved and loaded {path}")
    print("Q-values on 5 observations before saving:\n", np.round(before, 4))
    print("Q-values after loading:\n", np.round(after, 4))
    print(f"identical: {np.array_equal(before, after)}")

    for deterministic, mode in ((True, "posterior mean (deterministic=True)"), (False, "Thompson (deterministic=False)")):
        returns = [play_episode(model, args.seed + episode, deterministic) for episode in range(args.episodes)]
        print(f"{algo.__name__} {mode}: episode returns {returns}")

    print("With the zoo (saves to logs/<algo>/CartPole-v1_1/), then play its agent by Thompson sampling:")
    print(f"    sb3-bdqn-train --algo {args.algo} --env {ENV_ID} -f logs/ -n {args.timesteps}")
    print(f"    sb3-bdqn-enjoy --algo {args.algo} --env {ENV_ID} -f logs/ --action-mode thompson")


if __name__ == "__main__":
    main()
