#!/usr/bin/env bash
# BDQN's MinAtar preset with its fixed noise variance (1) and with noise_variance="auto" (estimated from the
# residuals at every posterior refresh), on tuning seeds that the MinAtar comparison never uses, 5e5 steps, evaluated
# as that comparison (every 5e4 steps, 10 episodes). One harness output folder per configuration. Resumable.
# Run from the repository root:
#   nohup bash benchmarks/results/bdqn_noise_tuning/run.sh > benchmarks/results/bdqn_noise_tuning/run.log 2>&1 &
# ENVS and SEEDS narrow it (default: Seaquest, Freeway, Breakout; seed 100).
set -euo pipefail
OUT=benchmarks/results/bdqn_noise_tuning
PY=${PYTHON:-.venv/bin/python}
ENVS=(${ENVS:-MinAtar/Seaquest-v1 MinAtar/Freeway-v1 MinAtar/Breakout-v1})
SEEDS=(${SEEDS:-100})
for env in "${ENVS[@]}"; do
  for config in fixed auto; do
    params=()
    [[ $config == auto ]] && params=(-- -params "noise_variance:'auto'")
    OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 "$PY" -m sb3_bdqn.zoo.benchmark --algos bdqn --envs "$env" -n 500000 \
      --seeds "${SEEDS[@]}" --eval-freq 50000 --eval-episodes 10 --jobs "${JOBS:-1}" --num-threads 1 \
      --out "$OUT/$config" "${params[@]}"
  done
done
