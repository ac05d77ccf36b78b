#!/usr/bin/env bash
# SUPERSEDED: SU as of commit 3e27b8a (pi_hat from joint draws of w at the acting spread, noise variance 5),
# whose defaults the authors' code did not have; the runs here were made with it. SU now follows the authors'
# tabular code (noise variance 1, pi_hat spread 0.01 std) and cannot run this configuration: see ../deepsea_su.
# Summarise the finished runs of run.sh (safe while it runs): results.csv + summary.md (the harness's
# --analyze-only), scaling.md (bsuite score, episodes to solve per N, diagonal depth, wall-clock) and the log-log plot
# docs/img/deepsea_su_joint_pi_scaling.png. Run from the repository root.
set -euo pipefail
OUT=benchmarks/results/deepsea_su_joint_pi
PY=${PYTHON:-.venv/bin/python}
ENVS=()
BUDGETS=()
for N in $(seq 10 2 50); do
  ENVS+=("DeepSea-v0@size=$N")
  BUDGETS+=($((10000 * N)))
done
OMP_NUM_THREADS=1 "$PY" -m sb3_bdqn.benchmark --algos su --envs "${ENVS[@]}" -n "${BUDGETS[@]}" --seeds 0 1 2 \
  --eval-episodes 2 --out "$OUT" --analyze-only > /dev/null
OMP_NUM_THREADS=1 "$PY" benchmarks/deepsea_scaling.py "$OUT" --png docs/img/deepsea_su_joint_pi_scaling.png --text "$OUT/scaling.md"
# With the BDQN / RLSVI-BDQN / DQN runs of benchmarks/results/deepsea_issue8 (N = 10, 20, 30; read only, finished
# runs found through their result.json markers while that sweep runs): scaling_all.md, /dev/null
OMP_NUM_THREADS=1 "$PY" benchmarks/deepsea_scaling.py "$OUT" benchmarks/results/deepsea_issue8/paper \
  benchmarks/results/deepsea_issue8/rlsvi --png /dev/null --text "$OUT/scaling_all.md" > /dev/null
