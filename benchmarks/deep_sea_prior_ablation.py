"""
Randomized prior functions through a learned torso on Deep Sea, with and without SU's successor-feature model in the
same network: which part explores.

Every variant shares one MLP 64-64 torso on the one-hot observation and bsuite's ``boot_dqn`` schedule (Adam 1e-3,
batch 128, an SGD step per env step from 128 transitions on, target network every 4 steps, gamma 0.99, gradient norm
clipped at 10, every transition kept). The ensemble: K linear Q heads on the torso, each plus a fixed random prior
MLP 50-50 of the observation scaled by ``--prior`` (boot_dqn's prior), one member drawn per episode, acted on
greedily, each trained on its own greedy target ``r + gamma max_a' Q_k_target(s', a')``.

- ``rpf``: the ensemble alone (boot_dqn with a shared torso);
- ``su_rpf``: SU's model in the same torso, ``Q_k = psi^T w + residual_k``: unit-norm ReLU reward features phi
  (d = 16) with ``phi^T w ~ r`` (MSE), successor features ``psi = phi + learned`` by a Huber TD loss towards
  ``phi + gamma psi_target(s', a_mean)`` with ``a_mean`` greedy on ``psi^T w``, and the members' heads learning
  ``Q_k - psi^T w`` (the baseline detached in their loss). ``--thompson 1`` adds SU's draw
  ``w + Sigma^1/2 z`` per episode (BLR of r on phi, unit prior and noise variances) to the baseline when acting;
- ``su_rpf_frozen``: as ``su_rpf`` with the members' heads on the detached torso, so that only SU's losses train it;
- ``su_rpf_ensemble_torso``: as ``su_rpf`` with SU's heads on the detached torso, so that only the members train it.

``--heads 1`` and ``--prior 0`` take out the ensemble or the prior. Each run stops at bsuite's solve episode. After
100 episodes a run records how many directions the torso's output spans over the N^2 cells (participation ratio
of the eigenvalues of its covariance: 1 when every cell maps to one direction).

Usage::

    python benchmarks/deep_sea_prior_ablation.py run OUT --variants rpf su_rpf --sizes 10 20 --seeds 100 101
    python benchmarks/deep_sea_prior_ablation.py report OUT
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch as th
from torch import nn
from torch.nn import functional as F

from sb3_bdqn.envs import DeepSea
from sb3_bdqn.envs.deep_sea_scoring import episodes_to_solve

VARIANTS = ["rpf", "su_rpf", "su_rpf_frozen", "su_rpf_ensemble_torso"]
N_ACTIONS = 2
BATCH_SIZE = 128
GAMMA = 0.99
TARGET_PERIOD = 4


def mlp(n_in: int, hidden: int, n_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, n_out))


class Network(nn.Module):
    """Shared torso; SU's phi, psi and w; K residual Q heads plus fixed random priors."""

    def __init__(
        self, n_inputs: int, n_heads: int, prior_scale: float, features_dim: int, torso_trained_by: str = "both"
    ) -> None:
        super().__init__()
        self.n_heads, self.prior_scale, self.features_dim = n_heads, prior_scale, features_dim
        self.torso_trained_by = torso_trained_by
        self.torso = nn.Sequential(nn.Linear(n_inputs, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU())
        self.reward_features = nn.Linear(64, N_ACTIONS * features_dim)
        self.successor_features = nn.Linear(64, N_ACTIONS * features_dim)
        self.reward_weights = nn.Parameter(th.zeros(features_dim))
        self.heads = nn.Linear(64, n_heads * N_ACTIONS)
        self.priors = nn.ModuleList([mlp(n_inputs, 50, N_ACTIONS) for _ in range(n_heads)])
        self.priors.requires_grad_(False)

    def forward(self, x: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """phi (B, |A|, d), psi (B, |A|, d) and the members' residual Q-values (B, K, |A|)."""
        h = self.torso(x)
        su_input = h.detach() if self.torso_trained_by == "ensemble" else h
        phi = F.normalize(F.relu(self.reward_features(su_input)).view(-1, N_ACTIONS, self.features_dim), dim=-1)
        psi = self.successor_features(su_input).view(-1, N_ACTIONS, self.features_dim) + phi.detach()
        heads_input = h.detach() if self.torso_trained_by == "su" else h
        priors = th.stack([prior(x) for prior in self.priors], dim=1)
        residual = self.heads(heads_input).view(-1, self.n_heads, N_ACTIONS) + self.prior_scale * priors
        return phi, psi, residual


def participation_ratio(features: th.Tensor) -> float:
    """How many directions the rows of ``features`` span: (sum of eigenvalues)^2 / sum of squared eigenvalues."""
    centred = features.double() - features.double().mean(dim=0)
    eigenvalues = th.linalg.eigvalsh(centred.T @ centred).clamp_min(0)
    return float(eigenvalues.sum() ** 2 / (eigenvalues**2).sum().clamp_min(1e-300))


def run_one(variant: str, size: int, seed: int, episodes: int, heads: int, prior: float, thompson: float) -> dict:
    th.manual_seed(seed)
    rng = np.random.default_rng(seed)
    th.set_num_threads(1)
    env = DeepSea(size, mapping_seed=seed)
    use_su = variant != "rpf"
    features_dim = 16
    torso_trained_by = {"su_rpf_frozen": "su", "su_rpf_ensemble_torso": "ensemble"}.get(variant, "both")
    net = Network(size * size, heads, prior, features_dim, torso_trained_by)
    target = Network(size * size, heads, prior, features_dim)
    target.load_state_dict(net.state_dict())
    optimizer = th.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=1e-3)
    gram = th.zeros(features_dim, features_dim, dtype=th.float64)
    capacity = size * episodes
    observations = np.zeros((capacity, size * size), np.float32)
    next_observations = np.zeros_like(observations)
    actions = np.zeros(capacity, np.int64)
    rewards = np.zeros(capacity, np.float32)
    terminals = np.zeros(capacity, np.float32)
    rows = th.arange(BATCH_SIZE)
    n, bad, treasures, solved, torso_directions = 0, [], 0, None, None
    start = time.perf_counter()
    for episode in range(episodes):
        if episode == 100:
            with th.no_grad():
                torso_directions = participation_ratio(net.torso(th.eye(size * size)))
        obs, _ = env.reset()
        member = int(rng.integers(heads))
        # SU's Thompson draw of w for this episode: w + Sigma^1/2 z, Sigma = (Phi^T Phi + I)^-1
        cholesky = th.linalg.cholesky(gram + th.eye(features_dim, dtype=th.float64))
        z = th.as_tensor(rng.standard_normal((features_dim, 1)))
        noise = th.linalg.solve_triangular(cholesky.T, z, upper=True).view(-1).float()
        done = False
        while not done:
            with th.no_grad():
                phi, psi, residual = net(th.as_tensor(obs.reshape(1, -1)))
                q = residual[0, member]
                if use_su:
                    q = q + psi[0] @ (net.reward_weights + thompson * noise)
            action = int(th.argmax(q))
            if use_su:
                taken = phi[0, action].double()
                gram += th.outer(taken, taken)
            next_obs, reward, terminated, truncated, info = env.step(action)
            done = terminated or truncated
            observations[n], next_observations[n] = obs.reshape(-1), next_obs.reshape(-1)
            actions[n], rewards[n], terminals[n] = action, reward, terminated
            n += 1
            obs = next_obs
            if n >= BATCH_SIZE:
                index = rng.integers(n, size=BATCH_SIZE)
                o, o2 = th.as_tensor(observations[index]), th.as_tensor(next_observations[index])
                a, r, d = th.as_tensor(actions[index]), th.as_tensor(rewards[index]), th.as_tensor(terminals[index])
                phi, psi, residual = net(o)
                with th.no_grad():
                    _, next_psi, next_residual = target(o2)
                    next_baseline = next_psi @ target.reward_weights if use_su else th.zeros(BATCH_SIZE, N_ACTIONS)
                    next_q = next_residual + next_baseline.unsqueeze(1)
                    q_targets = r[:, None] + GAMMA * (1 - d)[:, None] * next_q.max(dim=-1).values
                    mean_greedy = next_baseline.argmax(dim=-1)
                    psi_targets = phi[rows, a].detach() + GAMMA * (1 - d)[:, None] * next_psi[rows, mean_greedy]
                baseline = (psi @ net.reward_weights).detach() if use_su else th.zeros(BATCH_SIZE, N_ACTIONS)
                loss = F.mse_loss(residual[rows, :, a] + baseline[rows, a, None], q_targets)
                if use_su:
                    loss = loss + F.mse_loss(phi[rows, a] @ net.reward_weights, r)
                    loss = loss + F.smooth_l1_loss(psi[rows, a], psi_targets)
                optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(net.parameters(), 10)
                optimizer.step()
            if n % TARGET_PERIOD == 0:
                target.load_state_dict(net.state_dict())
        bad.append(info["bad_episode"])
        treasures += info["treasure"]
        solved = episodes_to_solve(bad, logged_only=True)
        if solved is not None:
            break
    seconds = time.perf_counter() - start
    return dict(solved_at=solved, treasures=int(treasures), episodes=len(bad), torso_directions_ep100=torso_directions,
                wall_clock_s=seconds)  # fmt: skip


def run(args: argparse.Namespace) -> None:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = out / "runs.jsonl"
    rows = [json.loads(line) for line in results.read_text().splitlines()] if results.exists() else []
    fields = ("variant", "size", "seed", "heads", "prior", "thompson", "episode_budget")
    done = {tuple(row[field] for field in fields) for row in rows}
    for size in args.sizes:
        for seed in args.seeds:
            for variant in args.variants:
                row = dict(variant=variant, size=size, seed=seed, heads=args.heads, prior=args.prior,
                           thompson=args.thompson, episode_budget=args.episodes)  # fmt: skip
                if tuple(row[field] for field in fields) in done:
                    continue
                row.update(run_one(variant, size, seed, args.episodes, args.heads, args.prior, args.thompson))
                with results.open("a") as file:
                    file.write(json.dumps(row) + "\n")
                print(json.dumps(row), flush=True)


def report(args: argparse.Namespace) -> None:
    rows = [json.loads(line) for line in (Path(args.out) / "runs.jsonl").read_text().splitlines()]
    print(
        "| variant | K | prior | Thompson on w | N | solved at (per seed) | treasures (per seed) | budget "
        "| torso directions, episode 100 | wall-clock s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    configs = sorted({(r["variant"], r["heads"], r["prior"], r["thompson"], r["size"], r["episode_budget"]) for r in rows})
    for variant, heads, prior, thompson, size, budget in configs:
        group = [r for r in rows if (r["variant"], r["heads"], r["prior"], r["thompson"], r["size"], r["episode_budget"])
                 == (variant, heads, prior, thompson, size, budget)]  # fmt: skip
        group.sort(key=lambda r: r["seed"])
        solved = ", ".join("not solved" if r["solved_at"] is None else str(r["solved_at"]) for r in group)
        found = ", ".join(str(r["treasures"]) for r in group)
        directions = ", ".join(
            "-" if r["torso_directions_ep100"] is None else f"{r['torso_directions_ep100']:.1f}" for r in group
        )
        clock = ", ".join(f"{r['wall_clock_s']:.0f}" for r in group)
        print(f"| {variant} | {heads} | {prior:g} | {thompson:g} | {size} | {solved} | {found} | {budget} ", end="")
        print(f"| {directions} | {clock} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    run_parser = commands.add_parser("run", help="run the missing (variant, size, seed) runs; appends to OUT/runs.jsonl")
    run_parser.add_argument("out")
    run_parser.add_argument("--variants", nargs="+", choices=VARIANTS, default=VARIANTS)
    run_parser.add_argument("--sizes", nargs="+", type=int, default=[10, 20])
    run_parser.add_argument("--seeds", nargs="+", type=int, default=[100, 101])
    run_parser.add_argument("--episodes", type=int, default=1500, help="episode budget per run")
    run_parser.add_argument("--heads", type=int, default=10, help="ensemble members K")
    run_parser.add_argument("--prior", type=float, default=5.0, help="scale of the fixed random prior (boot_dqn: 5)")
    run_parser.add_argument("--thompson", type=float, default=0.0, help="1 adds SU's per-episode draw of w when acting")
    report_parser = commands.add_parser("report", help="print the table of OUT/runs.jsonl")
    report_parser.add_argument("out")
    args = parser.parse_args()
    {"run": run, "report": report}[args.command](args)


if __name__ == "__main__":
    main()
