#!/usr/bin/env bash
# Deep Sea beyond bsuite's sweep: SU with the DeepSea-v0 preset of hyperparams/su.yml at N = 60, 80, 100 (seeds 0 1 2)
# and N = 120 (seed 0), up to 20,000 episodes per run (budget 20,000 N steps), stopping once solved (bsuite's rule:
# running bad-episode fraction < 0.9 at a logged episode; the run goes on to the 0.8 solve, as the bsuite sweep).
# Memory: the preset keeps the last 1,000,000 transitions (10,000 episodes at N = 100), and a float32 N x N one-hot
# observation would need 2 x 40 kB per transition at N = 100 (80 GB). So the observations are stored as uint8
# (gymnasium's DtypeObservation: the same 0/1 values) and once per transition (optimize_memory_usage; Deep Sea has
# no time limits, so handle_timeout_termination is off): about 10.4 GB per run at N = 100 (two fit side by side in 24 GB,
# JOBS=2), 14 GB at N = 120 (alone). Measured per episode: N = 60 0.3-0.4 s, N = 80 0.6 s, N = 100 0.84 s on an AMD EPYC
# (beside one other process); N = 100 0.44 s on an Intel Xeon with AVX-512 (two runs side by side).
# Resumable: finished runs are skipped, and a run longer than a session runs in parts. `pkill -TERM -f sb3_bdqn.zoo.benchmark`
# pauses the running run after its current episode (it saves its replay buffer, about 10 GB at N = 100, in its staging
# folder), and the same command resumes it. SIZES narrows the 3-seed sizes (e.g. SIZES=60) and then skips N = 120;
# SEEDS narrows their seeds (e.g. SEEDS=0).
# Run from the repository root:
#   nohup bash benchmarks/results/deepsea_su_large/run.sh > benchmarks/results/deepsea_su_large/run.log 2>&1 &
# Then: python benchmarks/deepsea_scaling.py benchmarks/results/deepsea_su benchmarks/results/deepsea_su_large \
#   --png docs/img/deepsea_su_large.png --text benchmarks/results/deepsea_su_large/scaling.md
set -euo pipefail
OUT=benchmarks/results/deepsea_su_large
PY=${PYTHON:-.venv/bin/python}
STOP="callback:[{'sb3_bdqn.envs.deep_sea_scoring.StopWhenDeepSeaSolved':{'thresholds':[0.9,0.8],'logged_only':True}}]"
MEMORY=("env_wrapper:[{'gymnasium.wrappers.DtypeObservation':{'dtype':'uint8'}}]" "optimize_memory_usage:True"
  "replay_buffer_kwargs:dict(handle_timeout_termination=False)")
run() {  # seeds, sizes...
  local seeds=$1; shift
  local envs=() budgets=()
  for N in "$@"; do
    envs+=("DeepSea-v0@size=$N")
    budgets+=($((20000 * N)))
  done
  OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 "$PY" -m sb3_bdqn.zoo.benchmark --algos su --envs "${envs[@]}" -n "${budgets[@]}" \
    --seeds $seeds --eval-episodes 2 --jobs "${JOBS:-1}" --num-threads 1 --out "$OUT" -- -params "$STOP" "${MEMORY[@]}"
}
run "${SEEDS:-0 1 2}" ${SIZES:-60 80 100}
if [[ -z "${SIZES:-}" ]]; then
  run "0" 120
fi
