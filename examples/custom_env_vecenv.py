"""
A custom Gymnasium environment, checked with SB3's ``check_env`` and trained by BDQN and SU on 4 parallel envs.

    python examples/custom_env_vecenv.py                     # 20k steps per algorithm (4 envs x 5k)
    python examples/custom_env_vecenv.py --timesteps 40000 --length 20

BDQN and SU need a ``Discrete`` action space (like DQN) and take any observation space their policy handles
(``MlpPolicy``: ``Box``; ``CnnPolicy``: images; ``MultiInputPolicy``: ``Dict``). With ``n_envs > 1`` each
environment acts on its own Thompson draw (BDQN here: redrawn every 100 steps; SU: when its episode ends).

Both train every 4 steps of the VecEnv (4 transitions from each env), 1 gradient step each time, as the Atari
settings of both papers. SU also accepts the per-episode schedule of the authors' tabular Deep Sea code on a VecEnv
(``train_freq=(1, "episode")``: after each episode that any env finishes), which SB3's own DQN refuses with
``n_envs > 1``.
"""

import argparse
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_bdqn import BDQN, SU


class Corridor(gym.Env[np.ndarray, np.int64]):
    """
    Walk right along a corridor to its far end (+1); every step costs 0.01.

    Observation: one-hot position (``Box(0, 1, (length,))``); actions: 0 = left, 1 = right (``Discrete(2)``).
    The episode terminates at the end of the corridor and is truncated after ``max_steps`` steps.

    :param length: number of cells; the optimal return is ``1 - 0.01 * (length - 1)``
    :param max_steps: time limit (default: 4 * length)
    """

    def __init__(self, length: int = 10, max_steps: int | None = None) -> None:
        if length < 2:
            raise ValueError(f"length must be at least 2, got {length}")
        self.length = length
        self.max_steps = 4 * length if max_steps is None else max_steps
        self.observation_space = spaces.Box(0.0, 1.0, shape=(length,), dtype=np.float32)
        self.action_space = spaces.Discrete(2)
        self.position = 0
        self.steps = 0

    def _observation(self) -> np.ndarray:
        observation = np.zeros(self.length, dtype=np.float32)
        observation[self.position] = 1.0
        return observation

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.position, self.steps = 0, 0
        return self._observation(), {}

    def step(self, action: np.int64) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.position = int(np.clip(self.position + (1 if action == 1 else -1), 0, self.length - 1))
        self.steps += 1
        terminated = self.position == self.length - 1
        reward = (1.0 if terminated else 0.0) - 0.01
        truncated = not terminated and self.steps >= self.max_steps
        return self._observation(), reward, terminated, truncated, {}


# Shared by both algorithms: torso, replay, warm-up, target period
COMMON: dict[str, Any] = dict(
    learning_rate=1e-3,
    buffer_size=50_000,
    learning_starts=1_000,
    batch_size=64,
    # a short horizon: a greedy policy that keeps walking into the left wall is clearly worse than walking right
    gamma=0.9,
    target_update_interval=500,
)
ALGOS: dict[str, tuple[type[BaseAlgorithm], dict[str, Any]]] = {
    "bdqn": (
        BDQN,
        dict(
            policy_kwargs=dict(net_arch=[64, 64], optimizer_class=th.optim.Adam),
            train_freq=4,
            sample_interval=100,
            posterior_update_interval=1_000,
            posterior_batch_size=10_000,
            prior_variance=1.0,
            loss="huber",
            loss_weights="mean",
        ),
    ),
    "su": (
        SU,
        dict(
            # as the control presets of hyperparams/su.yml: unit-norm phi(s, a), d = 32, torch's init of psi
            policy_kwargs=dict(
                net_arch=[64, 64], phi_net_arch=[], reward_features_dim=32, psi_init=None, normalize_reward_features=True
            ),
            train_freq=4,
            gradient_steps=1,
            sample_interval=None,
            resample_on_episode_end=True,
            max_grad_norm=10,
        ),
    ),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", choices=list(ALGOS), default=list(ALGOS))
    parser.add_argument("--timesteps", type=int, default=20_000, help="training steps per algorithm (all envs together)")
    parser.add_argument("--length", type=int, default=10, help="corridor length")
    parser.add_argument("--n-envs", type=int, default=4)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    th.set_num_threads(1)

    # SB3's checker: spaces, dtypes, reset/step signatures and seeding (raises or warns on a mistake)
    check_env(Corridor(args.length))
    print(f"check_env: Corridor(length={args.length}) follows the Gymnasium API")

    optimum = 1.0 - 0.01 * (args.length - 1)
    for name in args.algos:
        algo, kwargs = ALGOS[name]
        vec_env = make_vec_env(Corridor, n_envs=args.n_envs, seed=args.seed, env_kwargs=dict(length=args.length))
        model = algo("MlpPolicy", vec_env, seed=args.seed, device="cpu", **{**COMMON, **kwargs})
        model.learn(total_timesteps=args.timesteps)
        eval_env = make_vec_env(Corridor, n_envs=1, seed=args.seed + 1000, env_kwargs=dict(length=args.length))
        mean, std = evaluate_policy(model, eval_env, n_eval_episodes=args.eval_episodes, deterministic=True)
        print(
            f"{algo.__name__:4s} on {args.n_envs} envs, {model.num_timesteps} steps: "
            f"evaluation return {mean:.2f} +/- {std:.2f} (optimal {optimum:.2f})"
        )


if __name__ == "__main__":
    main()
