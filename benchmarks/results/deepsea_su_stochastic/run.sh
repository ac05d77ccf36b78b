#!/usr/bin/env bash
# bsuite's deep_sea_stochastic sweep: Successor Uncertainties with the DeepSea-v0 preset of hyperparams/su.yml on
# DeepSea-v0 with deterministic=False (a "right" fails w.p. 1/N, N(0, 1) reward noise in the two bottom corners),
# N = 10, 12, ..., 50, mapping seed 42 (bsuite's), seeds 0 1 2, up to min(2^N + 100, 10,000) episodes per run: bsuite's
# score of a size cannot change after 2^N + 100 episodes (that only binds for N = 10 and 12).
# A run stops once solved under bsuite's stochastic rule (sb3_bdqn.envs.deep_sea_scoring.StopWhenDeepSeaSolved with
# threshold 0.8, checked at the episodes bsuite logs from episode 100 on). Resumable: finished runs (result.json)
# are skipped, `pkill -TERM -f sb3_bdqn.zoo.benchmark` pauses the running ones (the same command resumes them), and a
# run killed otherwise restarts afresh. Run from the repository root:
#   nohup bash benchmarks/results/deepsea_su_stochastic/run.sh > benchmarks/results/deepsea_su_stochastic/run.log 2>&1 &
# SIZES narrows the sizes (e.g. SIZES="$(seq 10 2 30)"); JOBS (default 2) training processes at a time, one per core.
# SEEDS (default 0 1 2) and MAX_EPISODES (default 10000) set the seeds and the episode cap, e.g. for tuning seeds.
# PARAMS adds SU arguments over the preset and OUT names the output folder, e.g. the joint pi_hat of the noise study:
#   OUT=benchmarks/results/deepsea_su_stochastic_joint PARAMS="policy_draws:'joint' policy_noise_scale:1.0" bash ...
# Then: bash benchmarks/results/deepsea_su_stochastic/analyze.sh
set -euo pipefail
OUT=${OUT:-benchmarks/results/deepsea_su_stochastic}
PY=${PYTHON:-.venv/bin/python}
SIZES=(${SIZES:-$(seq 10 2 50)})
SEEDS=(${SEEDS:-0 1 2})
MAX_EPISODES=${MAX_EPISODES:-10000}
ENVS=()
BUDGETS=()
for N in "${SIZES[@]}"; do
  ENVS+=("DeepSea-v0@size=$N,deterministic=False")
  EPISODES=$(( (1 << N) + 100 < MAX_EPISODES ? (1 << N) + 100 : MAX_EPISODES ))
  BUDGETS+=($((EPISODES * N)))
done
STOP="callback:[{'sb3_bdqn.envs.deep_sea_scoring.StopWhenDeepSeaSolved':{'thresholds':[0.8],'min_episodes':100,'logged_only':True}}]"
OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 "$PY" -m sb3_bdqn.zoo.benchmark --algos su --envs "${ENVS[@]}" -n "${BUDGETS[@]}" \
  --seeds "${SEEDS[@]}" --eval-episodes 2 --jobs "${JOBS:-2}" --num-threads 1 --out "$OUT" -- -params "$STOP" ${PARAMS:-}
