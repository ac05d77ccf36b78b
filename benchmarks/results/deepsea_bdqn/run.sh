#!/usr/bin/env bash
# BDQN on Deep Sea: the paper's BDQN (DeepSea preset), BDQN with posterior_target_weights='sample'
# (RLSVI-style targets) and DQN at N = 10, 20, 30, 3000 episodes each (budget = 3000 N steps), seeds 0-2.
# Resumable: finished runs are skipped. Run from the repository root. posterior_target_weights was retired after
# these runs (docs/misc/experiments.md): the rlsvi command needs the code of commit ab7deab.
set -euo pipefail
OUT=benchmarks/results/deepsea_bdqn
COMMON=(--envs DeepSea-v0@size=10 DeepSea-v0@size=20 DeepSea-v0@size=30 -n 30000 60000 90000 --seeds 0 1 2
        --eval-episodes 2 --conf-dir benchmarks/hyperparams --jobs 1 --num-threads 1)
OMP_NUM_THREADS=1 python -m sb3_bdqn.zoo.benchmark --algos bdqn dqn "${COMMON[@]}" --out "$OUT/paper"
OMP_NUM_THREADS=1 python -m sb3_bdqn.zoo.benchmark --algos bdqn "${COMMON[@]}" --out "$OUT/rlsvi" -- \
  -params "posterior_target_weights:'sample'"
