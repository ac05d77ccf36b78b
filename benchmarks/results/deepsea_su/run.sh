#!/usr/bin/env bash
# Deep Sea, bsuite's sweep: Successor Uncertainties (hyperparams/su.yml DeepSea-v0: the authors'
# tabular settings, except that the replay keeps every transition)
# on bsuite's Deep Sea sweep N = 10, 12, ..., 50, seeds 0 1 2, up to 10,000 episodes per run (budget 10,000 N steps).
# A run stops once solved (sb3_bdqn.envs.deep_sea_scoring.StopWhenDeepSeaSolved): at the first episode that bsuite
# logs with a running bad-episode fraction < 0.8, by which time the 0.9 solve (bsuite's score) is in the log as well.
# The harness plans env-major, so the small sizes finish first. Resumable: finished runs (result.json) are skipped,
# an interrupted run restarts afresh. Run from the repository root:
#   nohup bash benchmarks/results/deepsea_su/run.sh > benchmarks/results/deepsea_su/run.log 2>&1 &
# JOBS (default 2) training processes at a time, one per core. Memory: the replay holds every transition, up to
# 10,000 episodes x N x 2 observations of N x N float32 (10 GB for a run at N = 50 that never solves).
# Then: python benchmarks/deepsea_scaling.py benchmarks/results/deepsea_su --png docs/img/deepsea_su_scaling.png
set -euo pipefail
OUT=benchmarks/results/deepsea_su
PY=${PYTHON:-.venv/bin/python}
SIZES=(${SIZES:-$(seq 10 2 50)})
ENVS=()
BUDGETS=()
for N in "${SIZES[@]}"; do
  ENVS+=("DeepSea-v0@size=$N")
  BUDGETS+=($((10000 * N)))
done
STOP="callback:[{'sb3_bdqn.envs.deep_sea_scoring.StopWhenDeepSeaSolved':{'thresholds':[0.9,0.8],'logged_only':True}}]"
OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 "$PY" -m sb3_bdqn.zoo.benchmark --algos su --envs "${ENVS[@]}" -n "${BUDGETS[@]}" \
  --seeds 0 1 2 --eval-episodes 2 --jobs "${JOBS:-2}" --num-threads 1 --out "$OUT" -- -params "$STOP"
