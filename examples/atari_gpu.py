"""
BDQN (and optionally SU) on an Atari game with the papers' settings, on the GPU when there is one.

    python examples/atari_gpu.py                                  # BDQN on Pong, 1e7 steps (a multi-day run)
    python examples/atari_gpu.py --algos bdqn su --timesteps 1000000
    python examples/atari_gpu.py --timesteps 500 --buffer-size 1000 --learning-starts 200 --eval-episodes 1
                                                                  # a miniature run that fits any CPU

The environment is SB3's standard Atari protocol, the one both presets use: ``make_atari_env`` (no-op starts,
frame skip 4 with a max over the last 2 frames, 84x84 grey, a terminal on each life lost, fire on reset, rewards
clipped to their sign) and ``VecFrameStack`` of 4 frames. Use the ``*NoFrameskip-v4`` ids (``ale-py`` ships
the ROMs).

Settings: the ``atari`` sections of ``hyperparams/bdqn.yml`` (the BDQN paper's: Nature CNN, centered RMSProp
2.5e-3, replay 1M, T_target 10k, T_sample 1k, T_bayes = B = 100k, prior variance 0.001) and of
``hyperparams/su.yml`` (the SU authors' Atari code: Adam 5e-5, d = 64, beta^2 = 1e-6); ``tests/test_examples.py``
checks that they stay equal to the yml files. The 1M-frame replay needs ~28 GB of RAM even with
``optimize_memory_usage``: pass a smaller ``--buffer-size`` on a small machine. ``device="auto"`` trains on
CUDA when it is available. The zoo runs the same presets::

    sb3-bdqn-train --algo bdqn --env PongNoFrameskip-v4 --device cuda --eval-freq 250000 --eval-episodes 10
"""

import argparse
import time
from typing import Any

import ale_py
import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_atari_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv, VecFrameStack

from sb3_bdqn import BDQN, SU
from sb3_bdqn.common.buffers import TruncationAwareReplayBuffer

gym.register_envs(ale_py)

# hyperparams/bdqn.yml, atari: the BDQN paper's settings (the optimiser is BDQN's default, the paper's centered RMSProp)
BDQN_KWARGS: dict[str, Any] = dict(
    buffer_size=1_000_000,
    # 1M frames only fit with each frame stored once; this buffer never samples ALE's time-limit truncations
    optimize_memory_usage=True,
    replay_buffer_class=TruncationAwareReplayBuffer,
    learning_rate=0.0025,
    gamma=0.99,
    batch_size=32,
    train_freq=4,
    gradient_steps=1,
    learning_starts=50_000,
    target_update_interval=10_000,
    tau=1.0,
    sample_interval=1_000,
    posterior_update_interval=100_000,
    posterior_batch_size=100_000,
    prior_variance=0.001,
    noise_variance=1.0,
    covariance_scale=1.0,
    loss_weights="sample",
    loss="mse",
    max_grad_norm=10,
)

# hyperparams/su.yml, atari: the SU authors' Atari code
SU_KWARGS: dict[str, Any] = dict(
    policy_kwargs=dict(
        features_extractor_kwargs=dict(features_dim=1024),
        net_arch=[],
        phi_net_arch=[],
        reward_features_dim=64,
        psi_init=None,
        normalize_reward_features="joint",
        shared_successor_features=True,
    ),
    buffer_size=1_000_000,
    optimize_memory_usage=True,
    replay_buffer_class=TruncationAwareReplayBuffer,
    learning_rate=5e-5,
    batch_size=32,
    learning_starts=100_000,
    gamma=0.99,
    train_freq=4,
    gradient_steps=1,
    reward_loss="huber",
    detach_reward_features=False,
    target_update_interval=10_000,
    tau=1.0,
    sample_interval=250,
    resample_on_episode_end=False,
    prior_variance=1e-6,
    noise_variance=1e-6,
    posterior_decay=1e-5,
    covariance_scale=1.0,
    n_policy_samples=100,
    policy_noise_scale=0.001,
    max_grad_norm=10,
)

ALGOS: dict[str, tuple[type[BaseAlgorithm], dict[str, Any]]] = {"bdqn": (BDQN, BDQN_KWARGS), "su": (SU, SU_KWARGS)}


def make_env(env_id: str, seed: int) -> VecEnv:
    """SB3's Atari wrappers (``AtariWrapper`` inside ``make_atari_env``) and 4 stacked frames."""
    return VecFrameStack(make_atari_env(env_id, n_envs=1, seed=seed), n_stack=4)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="PongNoFrameskip-v4")
    parser.add_argument("--algos", nargs="+", choices=list(ALGOS), default=["bdqn"])
    parser.add_argument("--timesteps", type=int, default=10_000_000, help="agent steps (4 frames each)")
    parser.add_argument("--buffer-size", type=int, default=None, help="replay size (default: the preset's 1M)")
    parser.add_argument("--learning-starts", type=int, default=None, help="random warm-up steps (default: the preset's)")
    parser.add_argument("--eval-episodes", type=int, default=10, help="full games played after training (0: none)")
    parser.add_argument("--device", default="auto", help="'auto' (CUDA when available), 'cuda' or 'cpu'")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    for name in args.algos:
        algo, preset = ALGOS[name]
        kwargs = dict(preset)
        if args.buffer_size is not None:
            kwargs["buffer_size"] = args.buffer_size
        if args.learning_starts is not None:
            kwargs["learning_starts"] = args.learning_starts
        env = make_env(args.env, args.seed)
        model = algo("CnnPolicy", env, seed=args.seed, device=args.device, **kwargs)
        print(f"Training {algo.__name__} on {args.env} for {args.timesteps} steps on {model.device}", flush=True)
        start = time.perf_counter()
        model.learn(total_timesteps=args.timesteps)
        seconds = time.perf_counter() - start
        games = [info["r"] for info in model.ep_info_buffer or []]  # the Monitor's full games (all lives), unclipped score
        print(
            f"{algo.__name__} trained {model.num_timesteps} steps in {seconds:.0f} s "
            f"({model.num_timesteps / seconds:.0f} steps/s); "
            f"last {len(games)} training games: mean score {np.mean(games) if games else float('nan'):.1f}"
        )
        env.close()
        if args.eval_episodes > 0:
            # Stochastic, as the zoo evaluates on Atari: greedy on the current Thompson draw (a greedy policy on the
            # posterior mean can get stuck, e.g. never pressing FIRE)
            eval_env = make_env(args.env, args.seed + 1000)
            mean, std = evaluate_policy(model, eval_env, n_eval_episodes=args.eval_episodes, deterministic=False)
            eval_env.close()
            print(f"{algo.__name__} {args.env}: evaluation score {mean:.1f} +/- {std:.1f} over {args.eval_episodes} games")
        del model
        if th.cuda.is_available():
            th.cuda.empty_cache()


if __name__ == "__main__":
    main()
