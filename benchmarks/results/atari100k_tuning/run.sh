#!/usr/bin/env bash
# Atari 100k tuning runs on the two tuning games (outside the benchmark's eight), tuning seed 100, then the final
# models' 100-game evaluation. Resumable: finished runs are skipped, paused ones resumed. Run from the repository root.
#   presets/: DQN and SU with hyperparams/atari100k; BDQN there with draws from Cov (covariance_scale 1, the presets'
#   first candidate: its RoadRunner run only)
#   bdqn_covariance_scale_{0.01,0.001}/: BDQN with scaled draws (0.001 is now the preset, so Assault ran without -params)
set -euo pipefail
TUNE=(--seeds 100 -n 100000 --eval-freq 50000 --eval-episodes 3 --conf-dir hyperparams/atari100k --num-threads 1)
OUT=benchmarks/results/atari100k_tuning
OMP_NUM_THREADS=1 python -m sb3_bdqn.zoo.benchmark --algos dqn su --envs RoadRunnerNoFrameskip-v4 AssaultNoFrameskip-v4 \
  "${TUNE[@]}" --jobs 2 --out "$OUT/presets"
OMP_NUM_THREADS=1 python -m sb3_bdqn.zoo.benchmark --algos bdqn --envs RoadRunnerNoFrameskip-v4 "${TUNE[@]}" --jobs 1 \
  --out "$OUT/bdqn_covariance_scale_0.01" -- -params covariance_scale:0.01
OMP_NUM_THREADS=1 python -m sb3_bdqn.zoo.benchmark --algos bdqn --envs RoadRunnerNoFrameskip-v4 AssaultNoFrameskip-v4 \
  "${TUNE[@]}" --jobs 1 --out "$OUT/bdqn_covariance_scale_0.001"
for folder in presets bdqn_covariance_scale_0.01 bdqn_covariance_scale_0.001; do
  OMP_NUM_THREADS=1 python benchmarks/atari100k.py evaluate "$OUT/$folder" --episodes 100
done
python benchmarks/atari100k.py report "$OUT/presets" "$OUT/bdqn_covariance_scale_0.001"
