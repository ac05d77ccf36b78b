"""
One SU run on Deep Sea with the authors' tabular settings (``SU_DEEP_SEA_KWARGS``) and optional overrides, printing the mean
and max diagonal depth and the treasures per 500 episodes, then one JSON line with bsuite's solve episodes.
The quick probe behind the settings choices in docs/misc/experiments.md (the sweep itself is benchmarks/results/deepsea_su).

    python benchmarks/su_deepsea_probe.py --size 40 --seed 100 --episodes 3000 policy_noise_scale=0.1

Solve episodes follow bsuite: the first logged episode whose running bad-episode fraction is below 0.9 (and 0.8);
the run stops at the 0.8 solve or after ``--episodes``.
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

from sb3_bdqn import SU
from sb3_bdqn.common import blr
from sb3_bdqn.envs.deep_sea_scoring import is_bsuite_logged
from sb3_bdqn.su import SU_DEEP_SEA_KWARGS


class DepthLog(BaseCallback):
    def __init__(self, report_every: int = 500) -> None:
        super().__init__()
        self.report_every = report_every
        self.depths: list[int] = []
        self.treasures = 0
        self.bad = 0
        self.solved: dict[float, int | None] = {0.9: None, 0.8: None}

    def unvisited_value(self) -> str:
        """Q of a never-visited (s, a), where psi keeps its initial weights (psi_init = 1: all ones): mean and std."""
        model = self.model
        assert isinstance(model, SU)
        ones = th.ones(1, 1, model.policy.su_net.reward_features_dim)
        # Sigma from the statistics now, without touching the run's own factor
        _, precision_cholesky = blr.posterior(model.policy.posterior.statistics(), model.prior_variance, model.noise_variance)
        mean = float(ones[0, 0] @ model.su_net.reward_weights.detach())
        std = float(blr.predictive_std(precision_cholesky, ones[0], th.zeros(1, dtype=th.long))[0])
        return f"unvisited Q: mean {mean:+.4f}, posterior std {std:.4f}"

    def _on_step(self) -> bool:
        for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
            if not done:
                continue
            self.depths.append(int(info["diagonal_depth"]))
            self.treasures += int(info["treasure"])
            self.bad += int(info["bad_episode"])
            episode = len(self.depths)
            for threshold, solved in self.solved.items():
                if solved is None and is_bsuite_logged(episode) and self.bad / episode < threshold:
                    self.solved[threshold] = episode
            if episode % self.report_every == 0:
                recent = self.depths[-self.report_every :]
                print(
                    f"episode {episode}: depth mean {np.mean(recent):.2f} max {max(recent)}, treasures {self.treasures}; "
                    + self.unvisited_value()
                )
        return self.solved[0.8] is None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, required=True)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=3000)
    parser.add_argument("overrides", nargs="*", help="SU arguments as name=python_literal")
    args = parser.parse_args()
    th.set_num_threads(1)
    overrides: dict[str, Any] = {name: eval(value) for name, value in (item.split("=", 1) for item in args.overrides)}
    settings = {**copy.deepcopy(SU_DEEP_SEA_KWARGS), **overrides}
    model = SU("MlpPolicy", gym.make("DeepSea-v0", size=args.size), seed=args.seed, **settings)
    log = DepthLog()
    start = time.perf_counter()
    model.learn(args.size * args.episodes, callback=log)
    summary = dict(
        size=args.size,
        seed=args.seed,
        overrides={name: repr(value) for name, value in overrides.items()},
        solved_at_0_9=log.solved[0.9],
        solved_at_0_8=log.solved[0.8],
        episodes=len(log.depths),
        treasures=log.treasures,
        mean_depth=round(float(np.mean(log.depths)), 3),
        wall_clock_s=round(time.perf_counter() - start),
    )
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
