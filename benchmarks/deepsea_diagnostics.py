"""
DeepSea exploration diagnostics of trained agents (no training): how deep do the agent's episodes go?

For each saved model (the zoo's ``DeepSea-v0.zip``), play ``--episodes`` episodes of the same DeepSea size:
BDQN with a fresh Thompson draw of the BLR weights per episode (``model.resample_weights()``, actions greedy on the
draw), DQN / DDQN greedily. Reported per model:

- ``mean_depth``: mean number of "right" moves made along the diagonal before the first "left" on it
  (uniformly random actions: ``sum_k 2^-k ~ 1``; the treasure needs depth N);
- ``P(depth>=N/2)`` and ``P(treasure)`` (depth N; uniformly random: ``2^-N``);
- ``distinct``: number of distinct action sequences among the episodes (1 = the draws do not change the policy);
- BDQN only: mean norm of the features ``phi`` over the reachable cells, and the fraction of reachable cells
  where ``phi == 0`` (then ``Q = 0`` for both actions whatever the draw, and the argmax tie picks action 0).

Usage: ``python benchmarks/deepsea_diagnostics.py RUN_FOLDER [RUN_FOLDER ...]`` (folders searched for
``DeepSea-v0.zip``, e.g. ``benchmarks/results/deepsea/logs/bdqn/DeepSea-v0_size10_1`` for seed 0).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3 import DQN

from sb3_bdqn import BDQN, DDQN
from sb3_bdqn.envs import DeepSea


def feature_stats(model: BDQN, size: int) -> tuple[float, float]:
    """
    :param model: a BDQN agent for DeepSea of side ``size``
    :param size: N
    :return: mean ``|phi|`` and fraction of cells with ``phi == 0``, over the reachable cells (column <= row)
    """
    cells = [(row, column) for row in range(size) for column in range(row + 1)]
    obs = th.zeros(len(cells), size, size)
    for index, (row, column) in enumerate(cells):
        obs[index, row, column] = 1.0
    with th.no_grad():
        norms = model.feature_net(obs.to(model.device)).norm(dim=1)
    return float(norms.mean()), float((norms == 0).float().mean())


def play(model: BDQN | DQN, thompson: bool, episodes: int) -> tuple[np.ndarray, int]:
    """
    :param model: the agent
    :param thompson: BDQN: redraw the Thompson weights each episode and act greedily on the draw
    :param episodes: number of episodes
    :return: diagonal depth of each episode, number of distinct action sequences
    """
    size = _size(model)
    env = DeepSea(size=size)
    depths, sequences = [], set()
    for _ in range(episodes):
        if thompson:
            model.resample_weights()  # type: ignore[union-attr]
        obs, _ = env.reset()
        depth, on_path, actions = 0, True, []
        for _ in range(size):
            row, column = env.position
            action = int(model.predict(obs[None], deterministic=not thompson)[0][0])
            actions.append(action)
            if row == column and on_path:
                if action == env.action_mapping[row, column]:
                    depth += 1
                else:
                    on_path = False
            obs, *_ = env.step(action)
        depths.append(depth)
        sequences.add(tuple(actions))
    return np.array(depths), len(sequences)


def _size(model: BDQN | DQN) -> int:
    shape = model.observation_space.shape
    assert shape is not None
    return int(shape[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="+", type=Path)
    parser.add_argument("--episodes", type=int, default=500)
    args = parser.parse_args()
    th.set_num_threads(1)
    for folder in args.folders:
        for path in sorted(folder.rglob("DeepSea-v0.zip")):
            algo = path.parent.parent.name
            model: BDQN | DQN
            if algo == "bdqn":
                model = BDQN.load(path, buffer_size=1, device="cpu")
            else:
                model = (DDQN if algo == "ddqn" else DQN).load(path, buffer_size=1, device="cpu")
            size = _size(model)
            depths, distinct = play(model, thompson=algo == "bdqn", episodes=args.episodes)
            line = (
                f"{path.parent}: algo={algo} N={size} mean_depth={depths.mean():.2f} "
                f"P(depth>=N/2)={np.mean(depths >= size / 2):.3f} P(treasure)={np.mean(depths == size):.3f} "
                f"distinct={distinct}/{args.episodes}"
            )
            if isinstance(model, BDQN):
                norm, zero = feature_stats(model, size)
                line += f" |phi|={norm:.3f} zero_phi_cells={zero:.2f}"
            print(line, flush=True)


if __name__ == "__main__":
    main()
