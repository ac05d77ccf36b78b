"""
Whether SU's reward features phi are still alive on Deep Sea: the head ends in a ReLU, and once every output unit is
off on every state, phi = 0, the reward regression has no gradient, and the BLR gets no data (Sigma stays where it
was, the prior for anything learned since).

Saved models (the zoo's run folders, ``DeepSea-v0.zip`` / ``best_model.zip``):

    python benchmarks/su_feature_liveness.py --models benchmarks/results/deepsea_su_large/logs/su/*/DeepSea-v0.zip

One training run with ``SU_DEEP_SEA_KWARGS`` plus overrides, one line per window of episodes:

    python benchmarks/su_feature_liveness.py --size 50 --seed 100 --episodes 2000 [--features-off] [name=value ...]
    python benchmarks/su_feature_liveness.py --size 50 --seed 100 --episodes 2000 \
        "policy_kwargs={'net_arch': [], 'phi_net_arch': [20], 'reward_features_dim': 20, 'psi_init': 1.0, \
        'normalize_reward_features': False, 'reward_weights_init': 'zero', 'reward_features_bias': False}"

Per model or window: ``units``, the output units of the phi head (|A| d) that are positive on at least one reachable
cell (column <= row); ``hidden``, the same for the head's hidden units; ``cells``, the share of reachable cells with
some phi(s, a) != 0 (and on the diagonal); ``data trace``, the trace of the BLR's data term sum phi phi^T (it grows
by |phi|^2 per observation, so a trace that stops growing means phi = 0 where the agent acts); ``std@untouched``, the
posterior std of Q = psi^T w at a cell that no update has touched (psi = psi_init, 1 in the Deep Sea settings), as a
share of the prior's (1: Sigma has not shrunk in that direction; SU's novelty signal). Training windows also
give the mean diagonal depth and the treasures. ``--features-off`` is the ablation: the head's output biases at -1e3
before training, so that phi = 0 throughout and SU explores through psi alone (unvisited (s, a) keep psi_init).
"""

import argparse
import copy
import time

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from su_noise_diagnostics import _literal  # the same name=value parsing (this script's folder is on sys.path)

from sb3_bdqn import SU
from sb3_bdqn.common import blr
from sb3_bdqn.envs import bsuite_solve_rule, episodes_to_solve
from sb3_bdqn.su import SU_DEEP_SEA_KWARGS


def liveness(model: SU) -> dict[str, float]:
    """:return: units and hidden units alive, the shares of reachable and diagonal cells with phi != 0, data trace"""
    size = int(model.observation_space.shape[0])  # type: ignore[index]
    rows, columns = np.tril_indices(size)
    cells = th.zeros(len(rows), size, size, device=model.device)
    cells[th.arange(len(rows)), th.as_tensor(rows), th.as_tensor(columns)] = 1.0
    net = model.su_net
    head = net.phi_net
    with th.no_grad():
        phi, _ = net.features(cells)
        hidden = net.torso(net.extract_features(cells, net.features_extractor))
        for layer in list(head)[:-2]:  # up to the output Linear and its ReLU
            hidden = layer(hidden)
    active = phi.flatten(1) > 0
    diagonal = th.as_tensor(rows == columns, device=model.device)
    statistics = model.policy.posterior.statistics()
    prior_variance, noise_variance = model.prior_variance, model.noise_variance
    _, precision_cholesky = blr.posterior(statistics, prior_variance, noise_variance)
    # A cell no update has touched keeps psi = psi_init (1, ..., 1): the std of its Q = psi^T w under Sigma
    untouched = th.full((1, net.reward_features_dim), float(net.psi_init or "nan"), dtype=th.float64)
    untouched_std = blr.predictive_std(precision_cholesky, untouched, th.zeros(1, dtype=th.long))[0]
    return dict(
        units=int(active.any(dim=0).sum()),
        n_units=active.shape[1],
        hidden=int((hidden > 0).any(dim=0).sum()) if len(head) > 2 else float("nan"),
        n_hidden=hidden.shape[1],
        cells=float(active.any(dim=1).float().mean()),
        diagonal_cells=float(active[diagonal].any(dim=1).float().mean()),
        data_trace=float(statistics.gram.diagonal(dim1=-2, dim2=-1).sum()),
        untouched_std=float(untouched_std / (prior_variance**0.5 * untouched.norm())),
    )


def describe(row: dict[str, float]) -> str:
    return (
        f"units {row['units']}/{row['n_units']} hidden {row['hidden']}/{row['n_hidden']} cells {row['cells']:.3f} "
        f"(diagonal {row['diagonal_cells']:.3f}) data trace {row['data_trace']:.4g} std@untouched "
        f"{row['untouched_std']:.3f}"
    )


class LivenessLog(BaseCallback):
    """One line per window of episodes: depth, treasures and :func:`liveness`; optionally stops once solved."""

    def __init__(self, window: int, stop_when_solved: bool = False) -> None:
        super().__init__()
        self.window = window
        self.stop_when_solved = stop_when_solved
        self.depths: list[int] = []
        self.treasures: list[int] = []
        self.bad: list[int] = []

    def solved_at(self) -> int | None:
        """:return: the solve episode under bsuite's deterministic rule (its logged episodes), or None"""
        return episodes_to_solve(self.bad, logged_only=True, **bsuite_solve_rule(True))  # type: ignore[arg-type]

    def _on_step(self) -> bool:
        for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
            if done:
                self.depths.append(int(info["diagonal_depth"]))
                self.treasures.append(int(info["treasure"]))
                self.bad.append(int(info["bad_episode"]))
                if len(self.depths) % self.window == 0:
                    model = self.model
                    assert isinstance(model, SU)
                    recent = slice(-self.window, None)
                    print(
                        f"ep {len(self.depths):6d} depth {np.mean(self.depths[recent]):6.2f} treasures "
                        f"{int(np.sum(self.treasures[recent])):4d} | {describe(liveness(model))}",
                        flush=True,
                    )
        return not (self.stop_when_solved and self.solved_at() is not None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="+", help="saved SU models on DeepSea-v0")
    parser.add_argument("--size", type=int, default=50)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--mapping-seed", type=int, default=42)
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--window", type=int, default=100)
    parser.add_argument(
        "--features-off",
        action="store_true",
        help="the ablation: the head's output biases set to -1e3 before training, so phi = 0 from the start",
    )
    parser.add_argument(
        "--compact-replay",
        action="store_true",
        help="uint8 observations stored once per transition, as benchmarks/results/deepsea_su_large/run.sh (N >= 60)",
    )
    parser.add_argument("--stop-when-solved", action="store_true", help="stop at bsuite's solve (0.9, logged episodes)")
    parser.add_argument("overrides", nargs="*", help="SU arguments as name=value")
    args = parser.parse_args()
    th.set_num_threads(1)
    if args.models:
        for path in args.models:
            model = SU.load(path, device="cpu", custom_objects=dict(buffer_size=1))
            size = int(model.observation_space.shape[0])  # type: ignore[index]
            print(f"{path}: N = {size}, episode {model.num_timesteps // size} | {describe(liveness(model))}", flush=True)
        return
    overrides = {name: _literal(value) for name, value in (item.split("=", 1) for item in args.overrides)}
    settings = {**copy.deepcopy(SU_DEEP_SEA_KWARGS), **overrides}
    env: gym.Env = gym.make("DeepSea-v0", size=args.size, mapping_seed=args.mapping_seed)
    if args.compact_replay:
        env = gym.wrappers.DtypeObservation(env, np.uint8)  # the same 0/1 values, a quarter of the memory
        settings.update(optimize_memory_usage=True, replay_buffer_kwargs=dict(handle_timeout_termination=False))
    env = Monitor(env, info_keywords=("bad_episode", "treasure", "diagonal_depth"))
    model = SU("MlpPolicy", env, seed=args.seed, **settings)
    if args.features_off:
        output = [layer for layer in model.su_net.phi_net if isinstance(layer, th.nn.Linear)][-1]
        if output.bias is None:
            parser.error("--features-off needs the head's biases (reward_features_bias=True)")
        with th.no_grad():
            output.bias.fill_(-1e3)
        model.su_net_target.load_state_dict(model.su_net.state_dict())
    print(
        f"N = {args.size}, seed {args.seed}, overrides {overrides}, features off: {args.features_off} | at the start: "
        f"{describe(liveness(model))}"
    )
    log = LivenessLog(args.window, stop_when_solved=args.stop_when_solved)
    start = time.perf_counter()
    model.learn(args.size * args.episodes, callback=log)
    first = next((k + 1 for k, treasure in enumerate(log.treasures) if treasure), None)
    print(
        f"episodes {len(log.depths)}, first treasure at {first}, treasures {sum(log.treasures)}, solved at "
        f"{log.solved_at()} (bsuite's rule), {time.perf_counter() - start:.0f} s",
        flush=True,
    )


if __name__ == "__main__":
    main()
