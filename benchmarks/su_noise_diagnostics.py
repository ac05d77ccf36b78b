"""
What SU's posterior does on Deep Sea under each noise source: one run, one diagnostic line per window of episodes.

    python benchmarks/su_noise_diagnostics.py --variant stochastic --size 20 --seed 100 --mapping-seed 7 \
        --episodes 3000 [name=value ...]

Variants of :class:`~sb3_bdqn.envs.DeepSea`: ``deterministic``; ``slip`` (a "right" fails w.p. 1/N, no reward noise);
``reward_noise`` (N(0, 1) on the final reward from the two end columns, no slip); ``stochastic`` (both: bsuite's
``deep_sea_stochastic``). SU runs with ``SU_DEEP_SEA_KWARGS`` plus the overrides. Per window:

- ``depth``: mean diagonal depth of the episodes played (uniformly random play: about 1), ``treasures`` in the window;
- ``draw_depth``: the mean depth along the diagonal of the greedy policies of 256 fresh draws from the posterior the
  agent acts with (``w + eps``, Sigma now), moving as the deterministic chain does: what the next episodes would
  reach without slips; ``P(draw=N)``: the fraction of draws that go right at every diagonal cell;
- ``blr_draw_depth``: the same for draws centred on the BLR mean of w instead of the SGD-trained w;
- ``z first3/reached``: Thompson's margin, the mean gap ``Q(right) - Q(left)`` under w in units of its posterior std
  ``sqrt(dpsi^T Sigma dpsi)``, averaged over the first three diagonal cells and over the cells reached (a draw goes
  right at a cell with probability Phi(z)); ``std first3``: that posterior std at the first three cells; ``corr``:
  the mean correlation of the draws' gaps between two diagonal cells reached (near 1: a draw that goes right at one
  cell goes right at all of them; near 0: independent coin flips, depth N with probability ~2^-N);
- ``gap@new``: at the first diagonal cell not yet reached, the mean of ``Q(right) - Q(left)`` under w and its
  posterior std ``sqrt(dpsi^T Sigma dpsi)``; ``r_std@new``: the posterior std of the reward of "right" there,
  ``sqrt(phi^T Sigma phi)`` (the novelty phi itself carries, before psi propagates it), and ``|phi|`` its norm;
- ``|phi| seen/unseen``: the mean norm of phi(s, a) over the reachable cells (column <= row) visited so far and over
  those never visited (features the reward regression never saw a target for); ``|w|``: the norm of the trained w
  (``phi^T w`` is unchanged by ``phi -> c phi, w -> w / c``, but the prior on w is not);
- ``sgd_step``: the per-episode change of w in posterior-std units, ``sqrt(dw^T Sigma^-1 dw / d)`` (a draw's noise
  has 1); ``w_vs_blr``: how far the SGD w sits from the BLR mean in the same units;
- ``H(pi_hat)``: mean entropy (nats; ln 2 = 0.69 is a coin) of pi_hat at the diagonal cells reached so far;
- ``bad``: the running fraction of bad episodes.

The last line is JSON: solve episodes under bsuite's rule for the variant (deterministic: 0.9 from episode 1; any
noisy variant: 0.8 from episode 100), the depth per window and the wall-clock.
"""

import argparse
import ast
import copy
import json
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor

from sb3_bdqn import SU
from sb3_bdqn.common import blr
from sb3_bdqn.envs import DeepSea, bsuite_solve_rule, episodes_to_solve
from sb3_bdqn.su import SU_DEEP_SEA_KWARGS

VARIANTS = {
    "deterministic": dict(deterministic=True),
    "slip": dict(deterministic=False, reward_noise=False),
    "reward_noise": dict(deterministic=False, slip=False),
    "stochastic": dict(deterministic=False),
}


class NoiseDiagnostics(BaseCallback):
    """Per-window diagnostics of an SU run on Deep Sea (see the module docstring)."""

    def __init__(self, window: int, n_draws: int = 256, stop_when_solved: bool = False) -> None:
        super().__init__()
        self.window = window
        self.n_draws = n_draws
        self.stop_when_solved = stop_when_solved
        self.depths: list[int] = []
        self.bad: list[int] = []
        self.treasures: list[int] = []
        self.sgd_steps: list[float] = []
        self.windows: list[dict[str, float]] = []
        self._last_weights: th.Tensor | None = None

    def _on_training_start(self) -> None:
        env = self.model.get_env().envs[0].unwrapped  # type: ignore[union-attr]
        assert isinstance(env, DeepSea)
        self.env = env
        self.deterministic = not (env.slip or env.reward_noise)
        size = env.size
        diagonal = th.zeros(size, size, size)
        for k in range(size):
            diagonal[k, k, k] = 1.0
        self.diagonal = diagonal
        self.visited = np.zeros((size, size), dtype=bool)
        self.visited[0, 0] = True
        rows, columns = np.tril_indices(size)
        self.cells = th.zeros(len(rows), size, size)
        self.cells[th.arange(len(rows)), th.as_tensor(rows), th.as_tensor(columns)] = 1.0
        self.cell_index = (rows, columns)
        self.right = th.as_tensor(np.array([env.action_mapping[k, k] for k in range(size)]), dtype=th.long)

    def _posterior(self) -> tuple[th.Tensor, th.Tensor]:
        model = self.model
        assert isinstance(model, SU)
        return blr.posterior(model.policy.posterior.statistics(), model.prior_variance, model.noise_variance)

    def _whitened(self, vector: th.Tensor, chol: th.Tensor) -> float:
        """sqrt(v^T Sigma^-1 v / d) with Sigma^-1 = L L^T: |L^T v| / sqrt(d)."""
        return float((chol[0].mT @ vector.to(th.float64)).norm() / vector.numel() ** 0.5)

    def _draw_depths(self, gaps: th.Tensor) -> th.Tensor:
        """Depth along the diagonal of each draw's greedy policy, from gaps Q(right) - Q(left) of shape (N, K)."""
        goes_right = gaps > 0
        failed = (~goes_right).float()
        # first k whose gap is not positive; N if none
        first = th.where(failed.any(dim=0), failed.argmax(dim=0), th.full((gaps.shape[1],), gaps.shape[0]))
        return first.float()

    def _on_step(self) -> bool:
        row, column = self.env.position
        if row < self.env.size:
            self.visited[row, column] = True
        for info, done in zip(self.locals["infos"], self.locals["dones"], strict=True):
            if done:
                self.depths.append(int(info["diagonal_depth"]))
                self.bad.append(int(info["bad_episode"]))
                self.treasures.append(int(info["treasure"]))
                self._episode_end()
        if self.stop_when_solved:
            return self.solved_at() is None
        return True

    def solved_at(self) -> int | None:
        return episodes_to_solve(self.bad, logged_only=True, **bsuite_solve_rule(self.deterministic))  # type: ignore[arg-type]

    def _episode_end(self) -> None:
        model = self.model
        assert isinstance(model, SU)
        weights = model.su_net.reward_weights.detach().to(th.float64).clone()
        mean, chol = self._posterior()
        if self._last_weights is not None:
            self.sgd_steps.append(self._whitened(weights - self._last_weights, chol))
        self._last_weights = weights
        if len(self.depths) % self.window:
            return
        with th.no_grad():
            phi, psi = model.su_net.features(self.diagonal)
        phi, psi = phi.to(th.float64), psi.to(th.float64)
        rows = th.arange(psi.shape[0])
        dpsi = psi[rows, self.right] - psi[rows, 1 - self.right]  # (N, d)
        zero = th.zeros_like(mean)
        eps = blr.sample_weights(zero, chol, self.n_draws)[:, 0]  # (K, d)
        sgd_depths = self._draw_depths(dpsi @ (weights + eps).T)
        blr_depths = self._draw_depths(dpsi @ (mean[0] + eps).T)
        reached = max(self.depths)
        new = min(reached, psi.shape[0] - 1)
        gap_mean = float(dpsi[new] @ weights)
        # L^-1 dpsi: its column norms are the gaps' posterior stds, its Gram matrix their covariances
        whitened = th.linalg.solve_triangular(chol[0], dpsi[: new + 1].T, upper=False)
        diagonal_stds = whitened.norm(dim=0)
        # Thompson's margin at each diagonal cell reached: the mean gap in units of its posterior std
        margins = (dpsi[: new + 1] @ weights) / diagonal_stds.clamp_min(1e-12)
        # How alike the draws' gaps are along the diagonal: deep exploration needs one draw to go right everywhere
        correlations = (whitened.T @ whitened) / th.outer(diagonal_stds, diagonal_stds).clamp_min(1e-24)
        pairs = th.triu_indices(new + 1, new + 1, offset=1)
        mean_correlation = float(correlations[pairs[0], pairs[1]].mean()) if new > 0 else float("nan")
        gap_std = float(diagonal_stds[new])
        phi_new = phi[new, self.right[new]].unsqueeze(0)
        with th.no_grad():
            cell_norms = model.su_net.features(self.cells)[0].norm(dim=-1).mean(dim=-1).numpy()
        seen = self.visited[self.cell_index]
        reward_std = float(blr.predictive_std(chol, phi_new, th.zeros(1, dtype=th.long))[0])
        # pi_hat as the agent estimates it (its own centre, spread and kind of draws), from the target network's w
        target_weights = model.su_net_target.reward_weights.detach()
        probabilities = model.policy_probabilities(psi.to(th.float32), target_weights)[: reached + 1]
        entropy = float(-(probabilities * probabilities.clamp_min(1e-12).log()).sum(dim=1).mean())
        recent = slice(-self.window, None)
        row = dict(
            episode=len(self.depths),
            depth=float(np.mean(self.depths[recent])),
            treasures=int(np.sum(self.treasures[recent])),
            draw_depth=float(sgd_depths.mean()),
            p_draw_n=float((sgd_depths == psi.shape[0]).float().mean()),
            blr_draw_depth=float(blr_depths.mean()),
            gap_new_mean=gap_mean,
            gap_new_std=gap_std,
            margin_first=float(margins[: min(3, new + 1)].mean()),
            margin_reached=float(margins.mean()),
            std_first=float(diagonal_stds[: min(3, new + 1)].mean()),
            gap_correlation=mean_correlation,
            reward_std_new=reward_std,
            phi_norm_new=float(phi_new.norm()),
            phi_norm_seen=float(cell_norms[seen].mean()),
            phi_norm_unseen=float(cell_norms[~seen].mean()) if (~seen).any() else float("nan"),
            sgd_step=float(np.mean(self.sgd_steps[recent])) if self.sgd_steps else float("nan"),
            w_vs_blr=self._whitened(weights - mean[0], chol),
            w_norm=float(weights.norm()),
            entropy=entropy,
            bad=float(np.mean(self.bad)),
        )
        self.windows.append(row)
        print(
            f"ep {row['episode']:5d} depth {row['depth']:5.2f} treasures {row['treasures']:3d} | draw_depth "
            f"{row['draw_depth']:5.2f} P(draw=N) {row['p_draw_n']:.2f} blr_draw_depth {row['blr_draw_depth']:5.2f} | "
            f"z first3/reached {row['margin_first']:+.2f}/{row['margin_reached']:+.2f} std first3 "
            f"{row['std_first']:.3f} corr {mean_correlation:+.2f} | gap@new {gap_mean:+.3f} +- {gap_std:.3f} (k={new}) "
            f"r_std@new {reward_std:.3f} |phi| "
            f"{row['phi_norm_new']:.2f} |phi| seen/unseen {row['phi_norm_seen']:.2f}/{row['phi_norm_unseen']:.2f} | "
            f"sgd_step {row['sgd_step']:.2f} w_vs_blr {row['w_vs_blr']:.2f} |w| {row['w_norm']:.2f} | "
            f"H(pi_hat) {entropy:.2f} | bad {row['bad']:.3f}",
            flush=True,
        )


def _literal(text: str) -> Any:
    """A Python literal, or the text itself (``policy_draws=joint`` needs no quotes)."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variant", choices=sorted(VARIANTS), required=True)
    parser.add_argument("--size", type=int, required=True)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--mapping-seed", type=int, default=42)
    parser.add_argument("--episodes", type=int, default=3000)
    parser.add_argument("--window", type=int, default=250)
    parser.add_argument("--stop-when-solved", action="store_true")
    parser.add_argument("overrides", nargs="*", help="SU arguments as name=value")
    args = parser.parse_args()
    th.set_num_threads(1)
    overrides = {name: _literal(value) for name, value in (item.split("=", 1) for item in args.overrides)}
    settings = {**copy.deepcopy(SU_DEEP_SEA_KWARGS), **overrides}
    env = Monitor(
        gym.make("DeepSea-v0", size=args.size, mapping_seed=args.mapping_seed, **VARIANTS[args.variant]),
        info_keywords=("bad_episode", "treasure", "diagonal_depth"),
    )
    model = SU("MlpPolicy", env, seed=args.seed, **settings)
    diagnostics = NoiseDiagnostics(args.window, stop_when_solved=args.stop_when_solved)
    start = time.perf_counter()
    model.learn(args.size * args.episodes, callback=diagnostics)
    summary = dict(
        variant=args.variant,
        size=args.size,
        seed=args.seed,
        mapping_seed=args.mapping_seed,
        overrides={name: repr(value) for name, value in overrides.items()},
        solved_at=diagnostics.solved_at(),
        episodes=len(diagnostics.depths),
        treasures=int(np.sum(diagnostics.treasures)),
        depth_per_window=[round(row["depth"], 2) for row in diagnostics.windows],
        wall_clock_s=round(time.perf_counter() - start),
    )
    print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    main()
