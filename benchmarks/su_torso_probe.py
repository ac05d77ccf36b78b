"""
Why a learned torso switches SU's deep exploration off, measured during one Deep Sea run.

SU with its constructor defaults (an MLP 64-64 torso; ``--preset deep_sea`` for ``SU_DEEP_SEA_KWARGS``, the tabular
heads) plus ``name=python_literal`` overrides, on ``DeepSea(size, deterministic, mapping_seed)``. Every ``--every``
episodes one line of:

- ``depth`` / ``treas``: mean diagonal depth of the window's episodes (uniformly random play: ~1) and the treasures so
  far;
- ``std new/seen``: posterior std of Q, ``sqrt(psi^T Sigma psi)``, averaged over the reachable (cell, action) pairs
  never taken, and over those taken (Sigma as of the last draw); tabular SU keeps the first well above the second;
- ``gap sd``: std over draws of ``Q~(s, right) - Q~(s, left)`` on the diagonal (mean over its cells), and ``gap mu``:
  the mean gap ``(psi_right - psi_left)^T w``;
- ``plan``: the diagonal depth that a draw's greedy policy plans (the run of diagonal cells where the draw prefers
  "right", from the top), mean over 256 draws (independent coin flips: ~1), and ``corr``: the correlation over draws
  of the gaps of consecutive diagonal cells (temporal consistency: 0 for independent draws);
- ``rank``: participation ratio of the eigenvalues of ``sum phi phi^T`` over the reachable pairs (how many
  directions phi spans there), ``live``: share of phi's units positive somewhere;
- ``cos new``: mean cosine between psi of never-taken pairs and the mean psi of taken ones (1: the torso gives
  unvisited pairs the successor features of visited ones).

    python benchmarks/su_torso_probe.py --size 10 --seed 100 --episodes 1500
    python benchmarks/su_torso_probe.py --size 10 --seed 100 --preset deep_sea
    python benchmarks/su_torso_probe.py --size 10 --seed 100 train_freq=1 batch_size=128 target_update_interval=4
"""

import argparse
import copy
import json
import time
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_bdqn import SU
from sb3_bdqn.envs import DeepSea
from sb3_bdqn.envs.deep_sea_scoring import bsuite_solve_rule, episodes_to_solve
from sb3_bdqn.su import SU_DEEP_SEA_KWARGS

N_DRAWS = 256


class TorsoProbe(BaseCallback):
    def __init__(self, env: DeepSea, every: int) -> None:
        super().__init__()
        self.env = env
        self.every = every
        size = env.size
        self.counts = np.zeros((size, size, 2), dtype=np.int64)
        self.depths: list[int] = []
        self.bad: list[int] = []
        self.treasures = 0
        self.rows: list[dict[str, float]] = []
        cells = [(row, col) for row in range(size) for col in range(row + 1)]
        self.cells = np.array(cells)
        obs = np.zeros((len(cells), size, size), dtype=np.float32)
        obs[np.arange(len(cells)), self.cells[:, 0], self.cells[:, 1]] = 1.0
        self.obs = th.as_tensor(obs)
        self.diagonal = np.array([i for i, (row, col) in enumerate(cells) if row == col])
        self.right = env.action_mapping[self.cells[:, 0], self.cells[:, 1]]

    def _on_step(self) -> bool:
        row, col = self._position
        self.counts[row, col, int(self.locals["actions"][0])] += 1
        info, done = self.locals["infos"][0], self.locals["dones"][0]
        if done:
            self.depths.append(int(info["diagonal_depth"]))
            self.bad.append(int(info["bad_episode"]))
            self.treasures += int(info["treasure"])
            if len(self.depths) % self.every == 0:
                self.report()
        return True

    @property
    def _position(self) -> tuple[int, int]:
        # The cell the action was taken in: the one before this step's move (the env has moved already)
        obs = self.model._last_obs
        assert obs is not None
        flat = int(np.argmax(np.asarray(obs)[0].reshape(-1)))
        return divmod(flat, self.env.size)

    def report(self) -> None:
        model = self.model
        assert isinstance(model, SU)
        policy = model.policy
        with th.no_grad():
            phi, psi = policy.su_net.features(self.obs)
            std = policy.posterior.q_std(psi).numpy()
            weights = policy.su_net.reward_weights.double()
            draws = weights + policy.posterior.draw_noise(N_DRAWS, model.covariance_scale)
            psi64 = psi.double()
            q_draws = th.einsum("nad,kd->kna", psi64, draws).numpy()
        taken = self.counts[self.cells[:, 0], self.cells[:, 1]] > 0
        index = np.arange(len(self.cells))
        right, left = self.right, 1 - self.right
        gaps = q_draws[:, index, right] - q_draws[:, index, left]
        mean_gap = (psi64[index, right] - psi64[index, left]) @ weights
        diag_gaps = gaps[:, self.diagonal]
        prefers = diag_gaps > 0
        plan = np.argmin(np.concatenate([prefers, np.zeros((N_DRAWS, 1), bool)], axis=1), axis=1).mean()
        corr = np.nanmean([np.corrcoef(diag_gaps[:, k], diag_gaps[:, k + 1])[0, 1] for k in range(diag_gaps.shape[1] - 1)])
        flat_phi = phi.reshape(-1, phi.shape[-1]).double()
        eig = th.linalg.eigvalsh(flat_phi.T @ flat_phi).clamp_min(0)
        rank = float(eig.sum() ** 2 / (eig**2).sum()) if eig.sum() > 0 else 0.0
        live = float((phi.reshape(phi.shape[0], -1) > 0).any(dim=0).float().mean())
        psi_flat = psi64.numpy().reshape(-1, psi.shape[-1])
        taken_flat = taken.reshape(-1)
        cos_new = float("nan")
        if taken_flat.any() and (~taken_flat).any():
            centre = psi_flat[taken_flat].mean(axis=0)
            new = psi_flat[~taken_flat]
            cos_new = float(np.mean(new @ centre / (np.linalg.norm(new, axis=1) * np.linalg.norm(centre) + 1e-12)))
        recent = self.depths[-self.every :]
        row = dict(
            episode=len(self.depths),
            depth=float(np.mean(recent)),
            treasures=self.treasures,
            std_new=float(std[~taken].mean()) if (~taken).any() else float("nan"),
            std_seen=float(std[taken].mean()),
            gap_sd=float(diag_gaps.std(axis=0).mean()),
            gap_mu=float(mean_gap[self.diagonal].mean()),
            plan=float(plan),
            corr=float(corr),
            rank=rank,
            live=live,
            cos_new=cos_new,
        )
        self.rows.append(row)
        print(
            f"ep {row['episode']:5d} depth {row['depth']:.2f} treas {row['treasures']:4d} | std new/seen "
            f"{row['std_new']:.3g}/{row['std_seen']:.3g} gap sd {row['gap_sd']:.3g} mu {row['gap_mu']:+.3g} | plan "
            f"{row['plan']:.2f} corr {row['corr']:+.2f} | rank {row['rank']:.1f} live {row['live']:.2f} "
            f"cos new {row['cos_new']:.2f}",
            flush=True,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=10)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--mapping-seed", type=int, default=None, help="default: the seed")
    parser.add_argument("--stochastic", action="store_true")
    parser.add_argument("--episodes", type=int, default=1500)
    parser.add_argument("--every", type=int, default=100)
    parser.add_argument("--preset", choices=["defaults", "deep_sea"], default="defaults")
    parser.add_argument("overrides", nargs="*", help="SU arguments as name=python_literal")
    args = parser.parse_args()
    th.set_num_threads(1)
    overrides: dict[str, Any] = {name: eval(value) for name, value in (item.split("=", 1) for item in args.overrides)}
    settings = copy.deepcopy(SU_DEEP_SEA_KWARGS) if args.preset == "deep_sea" else {}
    if "policy_kwargs" in overrides and "policy_kwargs" in settings:
        overrides["policy_kwargs"] = {**settings["policy_kwargs"], **overrides["policy_kwargs"]}
    settings.update(overrides)
    mapping_seed = args.seed if args.mapping_seed is None else args.mapping_seed
    env = DeepSea(args.size, deterministic=not args.stochastic, mapping_seed=mapping_seed)
    model = SU("MlpPolicy", env, seed=args.seed, device="cpu", **settings)
    probe = TorsoProbe(env, args.every)
    start = time.perf_counter()
    model.learn(args.size * args.episodes, callback=probe)
    rule = bsuite_solve_rule(not args.stochastic)
    solved = episodes_to_solve(
        probe.bad, threshold=float(rule["threshold"]), logged_only=True, min_episode=int(rule["min_episode"])
    )
    print(
        json.dumps(
            dict(
                size=args.size,
                seed=args.seed,
                mapping_seed=mapping_seed,
                stochastic=args.stochastic,
                preset=args.preset,
                overrides={name: repr(value) for name, value in overrides.items()},
                solved_at=solved,
                treasures=probe.treasures,
                episodes=len(probe.depths),
                wall_clock_s=round(time.perf_counter() - start, 1),
            )
        )
    )


if __name__ == "__main__":
    main()
