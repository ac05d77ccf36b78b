#!/usr/bin/env bash
# Summarise the finished runs of run.sh (safe while it runs): results.csv + summary.md (the harness's
# --analyze-only), scaling.md (bsuite score, episodes to solve per N, diagonal depth, wall-clock) and the log-log plot
# docs/img/deepsea_su_scaling.png. Run from the repository root.
set -euo pipefail
OUT=benchmarks/results/deepsea_su
PY=${PYTHON:-.venv/bin/python}
ENVS=()
BUDGETS=()
for N in $(seq 10 2 50); do
  ENVS+=("DeepSea-v0@size=$N")
  BUDGETS+=($((10000 * N)))
done
OMP_NUM_THREADS=1 "$PY" -m sb3_bdqn.zoo.benchmark --algos su --envs "${ENVS[@]}" -n "${BUDGETS[@]}" --seeds 0 1 2 \
  --eval-episodes 2 --out "$OUT" --analyze-only > /dev/null
OMP_NUM_THREADS=1 "$PY" benchmarks/deepsea_scaling.py "$OUT" --png docs/img/deepsea_su_scaling.png --text "$OUT/scaling.md"
# With the former SU sweep (10,000-transition replay, benchmarks/results/deepsea_su_replay10k) and the BDQN /
# RLSVI-BDQN / DQN runs of benchmarks/results/deepsea_bdqn (N = 10, 20, 30; read only): scaling_all.md and
# docs/img/deepsea_scaling_all.png
OMP_NUM_THREADS=1 "$PY" benchmarks/deepsea_scaling.py "$OUT" benchmarks/results/deepsea_su_replay10k \
  benchmarks/results/deepsea_bdqn/paper benchmarks/results/deepsea_bdqn/rlsvi --png docs/img/deepsea_scaling_all.png \
  --text "$OUT/scaling_all.md" > /dev/null
