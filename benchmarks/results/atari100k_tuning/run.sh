#!/usr/bin/env bash
# Atari 100k tuning runs: the presets of hyperparams/atari100k on the two tuning games (outside the benchmark's eight),
# tuning seed 100, then the final models' 100-episode evaluation. Resumable: finished runs are skipped, paused ones
# resumed. Run from the repository root.
set -euo pipefail
OUT=${OUT:-benchmarks/results/atari100k_tuning/presets}
OMP_NUM_THREADS=1 python -m sb3_bdqn.zoo.benchmark --algos dqn bdqn su \
  --envs RoadRunnerNoFrameskip-v4 AssaultNoFrameskip-v4 --seeds 100 -n 100000 \
  --eval-freq 50000 --eval-episodes 3 --conf-dir hyperparams/atari100k --out "$OUT" --jobs 2 --num-threads 1
OMP_NUM_THREADS=1 python benchmarks/atari100k.py evaluate "$OUT" --episodes 100
