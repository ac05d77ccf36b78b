"""
Overhead of BDQN over SB3's DQN, measured side by side in one run.

1. Wall-clock per env step of BDQN vs DQN (and DDQN, and SU) with the same torso, train_freq and gradient steps, in
   interleaved chunks of ``--chunk`` steps (the order alternates every round), on CartPole-v1 (MlpPolicy) and MinAtar
   Breakout (MinAtar CNN), and with ``--envs PongNoFrameskip-v4`` on the Nature CNN over 4 stacked Atari frames.
   BDQN's times include its amortised posterior updates, SU's its per-step BLR update.
2. Posterior update time vs plain no-grad forward passes of the same torso over the same B replay transitions
   (Nature CNN on 84x84x4 frames, d = 512, |A| = 18).
3. Peak memory of a posterior update beyond what the process held before it (resident set size sampled every
   millisecond in a fresh process per B), next to the size of the |A| d x d float64 matrices it must hold
   (statistics, precision and Cholesky factor): the rest is the streaming's working memory, bounded by the chunk.

    python benchmarks/overhead.py                      # all of it (~15 min on 2 CPU cores)
    python benchmarks/overhead.py --skip-steps --skip-memory --posterior-batch-size 100000 --device cuda
    python benchmarks/overhead.py --skip-posterior --skip-memory --models bdqn_two_passes \\
        --bdqn-posterior-update-interval 2000 --bdqn-posterior-batch-size 2000   # BDQN's step time at another schedule
"""

import argparse
import contextlib
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from typing import Any
from unittest import mock

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_atari_env
from stable_baselines3.common.torch_layers import NatureCNN
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecFrameStack, VecTransposeImage

from sb3_bdqn import BDQN, DDQN, SU

MODEL_NAMES = ("bdqn", "bdqn_two_passes", "bdqn_unflushed", "dqn", "dqn_fused", "ddqn", "su")
LABELS = {
    "bdqn": "BDQN stacked pass",
    "bdqn_two_passes": "BDQN two passes",
    "bdqn_unflushed": "BDQN two passes without denormal flushing",
    "dqn": "DQN",
    "dqn_fused": "DQN fused Adam",
    "ddqn": "DDQN",
    "su": "SU",
}


def make_env(env_id: str) -> gym.Env | VecEnv:
    if "NoFrameskip" in env_id:
        # SB3's Atari protocol (AtariWrapper, 84x84 grey frames) with 4 stacked frames, as the atari presets
        import ale_py

        gym.register_envs(ale_py)
        return VecFrameStack(make_atari_env(env_id, n_envs=1, seed=0), n_stack=4)
    if env_id.startswith("MinAtar/"):
        from minatar.gym import register_envs

        from sb3_bdqn.common.wrappers import MinAtarWrapper

        register_envs()
        return MinAtarWrapper(gym.make(env_id))
    return gym.make(env_id)


def denormal_share(model: BaseAlgorithm) -> float:
    """Share of the optimizer's running-moment entries that are float32 denormals (slow on x86 without flushing)."""
    tiny = th.finfo(th.float32).tiny
    moments = [
        value
        for state in model.policy.optimizer.state.values()
        for value in state.values()
        if isinstance(value, th.Tensor) and value.dtype == th.float32 and value.numel() > 1
    ]
    denormal = sum(int(((moment != 0) & (moment.abs() < tiny)).sum()) for moment in moments)
    return denormal / max(sum(moment.numel() for moment in moments), 1)


def step_times(env_id: str, policy_kwargs: dict, args: argparse.Namespace) -> tuple[dict[str, list[float]], dict]:
    common: dict[str, Any] = dict(
        buffer_size=50_000,
        learning_starts=1_000,
        batch_size=32,
        train_freq=4,
        gradient_steps=1,
        target_update_interval=1_000,
        learning_rate=1e-4,
        device=args.device,
        seed=0,
    )
    # By default the paper's ratios (T_sample = T_target / 10, T_bayes = B = 10 T_target) at T_target = 1000
    bdqn_kwargs: dict[str, Any] = dict(
        sample_interval=args.bdqn_sample_interval,
        posterior_update_interval=args.bdqn_posterior_update_interval,
        posterior_batch_size=args.bdqn_posterior_batch_size,
        policy_kwargs={**policy_kwargs, "optimizer_class": th.optim.Adam},
        **common,
    )
    # DQN at its final exploration rate throughout: a random action skips the forward pass, and the decay
    # would otherwise restart with every timed learn() call. DDQN has BDQN's number of forward passes per
    # gradient step (Eq. 9 needs the online torso at x' too), so BDQN / DDQN isolates the BLR machinery.
    epsilon: dict[str, Any] = dict(exploration_initial_eps=0.05, exploration_final_eps=0.05)

    def bdqn(double_q_joint_pass: bool, **kwargs: Any) -> BDQN:
        model = BDQN("MlpPolicy", make_env(env_id), **bdqn_kwargs, **kwargs)
        model.double_q_joint_pass = double_q_joint_pass
        return model

    factories: dict[str, Callable[[], BaseAlgorithm]] = {
        "bdqn": lambda: bdqn(True),
        "bdqn_two_passes": lambda: bdqn(False),
        # the CPU default without the denormal flushing of its gradient steps (sb3_bdqn.common.numerics), for comparison
        "bdqn_unflushed": lambda: bdqn(False),
        "dqn": lambda: DQN("MlpPolicy", make_env(env_id), policy_kwargs=policy_kwargs, **epsilon, **common),
        # SB3's DQN with the fused Adam kernel that SU uses by default: the like-for-like baseline for SU
        "dqn_fused": lambda: DQN(
            "MlpPolicy",
            make_env(env_id),
            policy_kwargs={**policy_kwargs, "optimizer_kwargs": {"fused": True}},
            **epsilon,
            **common,
        ),
        "ddqn": lambda: DDQN("MlpPolicy", make_env(env_id), policy_kwargs=policy_kwargs, **epsilon, **common),
        # SU with the heads, schedule and draws of its CartPole / MinAtar presets (hyperparams/su.yml) on the same torso
        "su": lambda: SU(
            "MlpPolicy",
            make_env(env_id),
            sample_interval=250,
            resample_on_episode_end=False,
            n_policy_samples=100,
            max_grad_norm=10,
            policy_kwargs={**policy_kwargs, "phi_net_arch": [], "reward_features_dim": 64, "psi_init": None},
            **common,
        ),
    }
    models = {name: factories[name]() for name in MODEL_NAMES if name in args.models or name == "dqn"}

    def learn(name: str, steps: int, **kwargs: Any) -> None:
        if name != "bdqn_unflushed":
            models[name].learn(steps, **kwargs)
            return
        with mock.patch("sb3_bdqn.bdqn.flushed_denormals", lambda device: contextlib.nullcontext()):
            models[name].learn(steps, **kwargs)

    times: dict[str, list[float]] = {name: [] for name in models}
    for name in models:
        learn(name, common["learning_starts"] + args.chunk)  # warm-up past learning_starts
    names = list(models)
    for round_ in range(args.rounds):
        for name in names[round_ % len(names) :] + names[: round_ % len(names)]:  # rotate the order
            start = time.perf_counter()
            learn(name, args.chunk, reset_num_timesteps=False)
            times[name].append((time.perf_counter() - start) / args.chunk)
    return times, models


def timed(function: Callable[[], object], repeats: int) -> list[float]:
    durations = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        if th.cuda.is_available():
            th.cuda.synchronize()
        durations.append(time.perf_counter() - start)
    return durations


def filled_cnn_model(batch: int, device: str) -> BDQN:
    """A Nature-CNN BDQN (|A| = 18, d = 512) whose replay buffer holds ``batch + 1`` random 84x84x4 frames."""
    from stable_baselines3.common.envs import FakeImageEnv

    n_actions = 18
    fake = FakeImageEnv(screen_height=84, screen_width=84, n_channels=4, discrete=True)
    fake.action_space = gym.spaces.Discrete(n_actions)
    env = VecTransposeImage(DummyVecEnv([lambda: fake]))
    model = BDQN(
        "CnnPolicy",
        env,
        buffer_size=batch + 1,
        posterior_batch_size=batch,
        optimize_memory_usage=True,
        replay_buffer_kwargs=dict(handle_timeout_termination=False),
        device=device,
        seed=0,
    )
    rng = np.random.default_rng(0)
    assert model.replay_buffer is not None
    obs_shape = model.observation_space.shape
    assert obs_shape is not None
    for _ in range(batch + 1):
        model.replay_buffer.add(
            rng.integers(0, 256, size=(1, *obs_shape), dtype=np.uint8),
            rng.integers(0, 256, size=(1, *obs_shape), dtype=np.uint8),
            rng.integers(0, n_actions, size=(1, 1)),
            rng.normal(size=1).astype(np.float32),
            np.zeros(1, dtype=np.float32),
            [{}],
        )
    return model


def posterior_update_timing(args: argparse.Namespace) -> None:
    batch = args.posterior_batch_size
    model = filled_cnn_model(batch, args.device)
    chunk = model.posterior_chunk_samples()

    def forward(networks: tuple[str, ...]) -> Callable[[], None]:
        def run() -> None:
            with th.no_grad():
                for start in range(0, batch, chunk):
                    data = model.replay_buffer.sample(min(chunk, batch - start))  # type: ignore[union-attr]
                    for net in networks:
                        if net == "online(x)":
                            model.feature_net(data.observations)
                        elif net == "online(x')":
                            model.feature_net(data.next_observations)
                        else:
                            model.feature_net_target(data.next_observations)

        return run

    def perturb_target() -> None:
        with th.no_grad():
            for parameter in model.feature_net_target.parameters():
                parameter.add_(1e-3)

    one_pass = forward(("online(x)",))
    needed_passes = forward(("online(x)", "online(x')", "target(x')"))
    synced_passes = forward(("online(x)", "online(x')"))
    results: dict[str, list[float]] = {name: [] for name in ("one", "needed", "update", "synced", "update_synced")}
    for _ in range(args.repeats):
        perturb_target()
        results["one"] += timed(one_pass, 1)
        results["needed"] += timed(needed_passes, 1)
        results["update"] += timed(model.update_posterior, 1)
        model.feature_net_target.load_state_dict(model.feature_net.state_dict())
        results["synced"] += timed(synced_passes, 1)
        results["update_synced"] += timed(model.update_posterior, 1)
    median = {name: float(np.median(values)) for name, values in results.items()}
    print(
        f"\nPosterior update, Nature CNN d=512 |A|=18, B={batch}, device={model.device}, chunk={chunk}, {args.repeats} repeats"
    )
    print(f"  plain forward, online torso over the B observations x     : {median['one']:8.2f} s")
    print(f"  plain forward, online(x) + online(x') + target(x')        : {median['needed']:8.2f} s")
    print(f"  posterior update (target torso != online torso)           : {median['update']:8.2f} s")
    print(f"  plain forward, online(x) + online(x') (target == online)  : {median['synced']:8.2f} s")
    print(f"  posterior update right after a target update              : {median['update_synced']:8.2f} s")
    print(f"  ratio update / its forward passes (target != online)      : {median['update'] / median['needed']:8.3f}")
    print(f"  ratio update / its forward passes (right after target upd): {median['update_synced'] / median['synced']:8.3f}")
    print(f"  ratio update / one plain pass over x (target != online)   : {median['update'] / median['one']:8.3f}")
    print(f"  ratio update / one plain pass over x (after target update): {median['update_synced'] / median['one']:8.3f}")


def resident_bytes() -> int:
    with open("/proc/self/statm") as file:
        return int(file.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def measure_refresh_memory(batch: int) -> None:
    """Child process: print the refresh's peak resident memory above the level before it, in bytes."""
    model = filled_cnn_model(batch, "cpu")
    model.posterior_batch_size = 1_000
    model.update_posterior()  # a small first update: allocator warm-up, lazily loaded kernels
    model.posterior_batch_size = batch
    with th.no_grad():
        for parameter in model.feature_net_target.parameters():
            parameter.add_(1e-3)  # target != online: the costlier case, three torso passes per chunk
    baseline, peak, done = resident_bytes(), [0], threading.Event()

    def poll() -> None:
        while not done.is_set():
            peak[0] = max(peak[0], resident_bytes())
            time.sleep(0.001)

    thread = threading.Thread(target=poll)
    thread.start()
    model.update_posterior()
    done.set()
    thread.join()
    head = model.policy.blr_head
    matrices = 3 * head.n_actions * head.features_dim**2 * 8  # statistics, precision, Cholesky factor (float64)
    print(f"{max(peak[0] - baseline, 0)} {matrices} {model.posterior_chunk_samples()}")


def refresh_memory(args: argparse.Namespace) -> None:
    print("\nPosterior update peak memory, Nature CNN d=512 |A|=18, CPU, fresh process per B, target != online")
    for batch in args.memory_batch_sizes:
        command = [sys.executable, __file__, "--measure-memory", str(batch), "--threads", str(args.threads)]
        peak, matrices, chunk = (int(value) for value in subprocess.check_output(command, text=True).split()[-3:])
        print(
            f"  B={batch:>7}: peak above the pre-update level {peak / 2**20:7.1f} MB; of which the |A| d^2 float64 "
            f"matrices {matrices / 2**20:.1f} MB; the rest (streaming, chunk={chunk}) {(peak - matrices) / 2**20:7.1f} MB"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--chunk", type=int, default=5_000, help="env steps per timed chunk")
    parser.add_argument("--rounds", type=int, default=4, help="interleaved rounds per algorithm")
    parser.add_argument("--posterior-batch-size", type=int, default=10_000, help="B for the update timing")
    parser.add_argument("--repeats", type=int, default=2, help="repeats of the update timing")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    parser.add_argument("--skip-steps", action="store_true")
    parser.add_argument("--skip-posterior", action="store_true")
    parser.add_argument("--skip-memory", action="store_true")
    parser.add_argument("--memory-batch-sizes", nargs="+", type=int, default=[10_000, 100_000])
    parser.add_argument("--bdqn-sample-interval", type=int, default=100, help="BDQN's T_sample in the step timing")
    parser.add_argument("--bdqn-posterior-update-interval", type=int, default=10_000, help="BDQN's T_bayes in the step timing")
    parser.add_argument(
        "--bdqn-posterior-batch-size", type=int, default=10_000, help="BDQN's B in the step timing (refreshes included)"
    )
    parser.add_argument("--measure-memory", type=int, default=None, help=argparse.SUPPRESS)  # child process
    parser.add_argument(
        "--envs",
        nargs="+",
        choices=["CartPole-v1", "MinAtar/Breakout-v1", "PongNoFrameskip-v4"],
        default=["CartPole-v1", "MinAtar/Breakout-v1"],
    )
    parser.add_argument(
        "--models", nargs="+", choices=MODEL_NAMES, default=list(MODEL_NAMES), help="what to time (DQN always: the baseline)"
    )
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    if args.measure_memory is not None:
        measure_refresh_memory(args.measure_memory)
        return

    if not args.skip_steps:
        from sb3_bdqn.common.torch_layers import MinAtarCNN

        cases: dict[str, dict[str, Any]] = {
            "CartPole-v1": dict(net_arch=[64, 64]),
            "MinAtar/Breakout-v1": dict(features_extractor_class=MinAtarCNN, net_arch=[]),
            # Nature CNN on 4 stacked 84x84 frames: where the torso, not the per-op overhead, dominates a step
            "PongNoFrameskip-v4": dict(features_extractor_class=NatureCNN, net_arch=[]),
        }
        print(
            f"Step time, {args.rounds} interleaved rounds of {args.chunk} steps, train_freq 4, 1 gradient step, batch 32, "
            f"DQN epsilon 0.05, BDQN T_sample {args.bdqn_sample_interval}, T_bayes {args.bdqn_posterior_update_interval:,}, "
            f"B {args.bdqn_posterior_batch_size:,}, SU d = 64, 100 pi_hat draws, T_sample 250, "
            f"{args.threads} torch threads. "
            "DDQN and BDQN (Eq. 9) need one more torso forward per gradient step than DQN; "
            "BDQN runs it stacked with x (double_q_joint_pass=True; default on GPUs) or as a second pass (default on CPU)."
        )
        for env_id in args.envs:
            times, models = step_times(env_id, cases[env_id], args)
            ms = {name: np.array(values) for name, values in times.items()}
            print(f"  {env_id:20s} ms/step " + ", ".join(f"{LABELS[name]} {1e3 * t.mean():.3f}" for name, t in ms.items()))
            ratios = [(name, "dqn") for name in ms if name != "dqn"]
            ratios += [pair for pair in (("bdqn", "ddqn"), ("su", "dqn_fused")) if set(pair) <= ms.keys()]
            for name, baseline in ratios:
                ratio = ms[name].sum() / ms[baseline].sum()
                rounds = ", ".join(f"{r:.2f}" for r in ms[name] / ms[baseline])
                print(f"  {'':20s} {LABELS[name]} / {LABELS[baseline]} {ratio:.3f} (rounds {rounds})")
            print(
                f"  {'':20s} optimizer moments that are float32 denormals at the end (BDQN and SU flush them during "
                f"their gradient steps, SB3's DQN does not): "
                + ", ".join(f"{name} {100 * denormal_share(model):.1f}%" for name, model in models.items())
            )
    if not args.skip_posterior:
        posterior_update_timing(args)
    if not args.skip_memory:
        refresh_memory(args)


if __name__ == "__main__":
    main()
