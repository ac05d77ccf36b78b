"""
Action gaps of the final models of a benchmark sweep (``python -m sb3_bdqn.zoo.benchmark --out DIR``), on the states
that each model's own greedy play visits: mean Q, the mean gap between the best and the worst action and between the
best and the second, and for SU the posterior std of Q (what its Thompson draws perturb Q by) and |psi|.

Small gaps next to the draws' noise would mean Thompson sampling acts nearly at random; gaps of the same size in
DQN's models mean they are the task's, not the algorithm's. The greedy returns of these fresh episodes also show how
noisy a 10-episode evaluation is.

    python benchmarks/action_gaps.py --out benchmarks/results/minatar_control --env MinAtar/SpaceInvaders-v1
"""

import argparse
import ast
import csv
from pathlib import Path

import numpy as np
import torch as th
from rl_zoo3.utils import ALGOS, create_test_env, get_saved_hyperparams

from sb3_bdqn import SU
from sb3_bdqn.zoo import register_algos, register_envs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="the sweep's --out folder (its results.csv)")
    parser.add_argument("--env", required=True, help="env label as in results.csv")
    parser.add_argument("--episodes", type=int, default=5, help="greedy episodes per model")
    args = parser.parse_args()
    th.set_num_threads(1)
    register_algos(strict=True)
    register_envs(args.env)
    with open(args.out / "results.csv") as file:
        rows = [row for row in csv.DictReader(file) if row["env"] == args.env]
    if not rows:
        raise SystemExit(f"--env {args.env}: no runs in {args.out / 'results.csv'}")
    print(f"{args.env}: {args.episodes} greedy episodes per final model (seeds 1000..)")
    for row in sorted(rows, key=lambda row: (row["algo"], int(row["seed"]))):
        run_dir = Path(row["run_dir"])
        name = row["env_id"].replace("/", "-")
        if not (run_dir / f"{name}.zip").exists():
            print(f"{row['algo']:5s} seed {row['seed']}: no saved model in {run_dir}")
            continue
        stats_path = run_dir / name
        hyperparams, _ = get_saved_hyperparams(str(stats_path))
        env_kwargs = ast.literal_eval(row["env_kwargs"]) if row["env_kwargs"] else {}
        env = create_test_env(
            row["env_id"], stats_path=str(stats_path), seed=1000, should_render=False, hyperparams=hyperparams,
            env_kwargs={**hyperparams.get("env_kwargs", {}), **env_kwargs},
        )  # fmt: skip
        model = ALGOS[row["algo"]].load(run_dir / f"{name}.zip", device="cpu")
        observations: list[np.ndarray] = []
        returns: list[float] = []
        obs = env.reset()
        while len(returns) < args.episodes:
            assert isinstance(obs, np.ndarray), "Box observations only"
            observations.append(obs)
            action, _ = model.predict(obs, deterministic=True)
            obs, _, dones, infos = env.step(action)
            if dones[0] and "episode" in infos[0]:
                returns.append(infos[0]["episode"]["r"])
        obs_tensor, _ = model.policy.obs_to_tensor(np.concatenate(observations))
        with th.no_grad():
            q_values = model.q_net(obs_tensor).sort(dim=1, descending=True).values  # type: ignore[attr-defined]
            extra = ""
            if isinstance(model, SU):
                psi = model.su_net.successor_features(obs_tensor)
                extra = f"  std of Q {model.policy.posterior.q_std(psi).mean():.3f}  |psi| {psi.norm(dim=-1).mean():.1f}"
        print(
            f"{row['algo']:5s} seed {row['seed']}: greedy return {np.mean(returns):6.1f} "
            f"({', '.join(f'{r:g}' for r in returns)})  mean Q {q_values.mean():6.2f}  "
            f"best-worst {(q_values[:, 0] - q_values[:, -1]).mean():.3f}  "
            f"best-second {(q_values[:, 0] - q_values[:, 1]).mean():.4f}{extra}"
        )


if __name__ == "__main__":
    main()
