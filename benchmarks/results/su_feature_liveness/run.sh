#!/usr/bin/env bash
# Whether SU's reward features phi stay alive on the deterministic Deep Sea, and what explores when they do not
# (benchmarks/su_feature_liveness.py; docs/results/deepsea.md, "What explores at these sizes"). Tuning seeds 100 and
# 101, mapping seed 42, N = 50 for 3,000 episodes: the Deep Sea settings (SU_DEEP_SEA_KWARGS), the same with the phi
# head switched off from the start (--features-off), and with a phi head without biases. N = 100: the head switched
# off, with the replay of ../deepsea_su_large/run.sh, up to bsuite's solve. Then the saved models of the N = 100 and 120 runs.
# The models are the N = 100 and 120 runs' of ../deepsea_su_large/run.sh, kept in their (git-ignored) run folders. An argument
# runs one part (n50, n100 or models; the two runs' parts side by side: one core each). Run from the repository root:
#   nohup bash benchmarks/results/su_feature_liveness/run.sh [n50|n100|models] > /dev/null 2>&1 &
set -euo pipefail
OUT=benchmarks/results/su_feature_liveness
PY=${PYTHON:-.venv/bin/python}
NO_BIAS="policy_kwargs={'net_arch': [], 'phi_net_arch': [20], 'reward_features_dim': 20, 'psi_init': 1.0, \
'normalize_reward_features': False, 'reward_weights_init': 'zero', 'reward_features_bias': False}"
live() {  # output name, arguments...
  local name=$1; shift
  [[ -s "$OUT/$name.txt" ]] && return  # finished before
  OMP_NUM_THREADS=1 "$PY" -W ignore benchmarks/su_feature_liveness.py "$@" > "$OUT/$name.tmp" && mv "$OUT/$name.tmp" "$OUT/$name.txt"
}
PART=${1:-all}
if [[ $PART == all || $PART == n50 ]]; then
  for seed in 100 101; do
    live "n50_seed${seed}_preset" --size 50 --seed $seed --episodes 3000
    live "n50_seed${seed}_features_off" --size 50 --seed $seed --episodes 3000 --features-off
    live "n50_seed${seed}_no_bias" --size 50 --seed $seed --episodes 3000 "$NO_BIAS"
  done
fi
if [[ $PART == all || $PART == n100 ]]; then
  live n100_seed100_features_off --size 100 --seed 100 --episodes 20000 --window 250 --features-off --compact-replay \
    --stop-when-solved
fi
if [[ $PART == all || $PART == models ]]; then
  live models_deepsea_su_large --models benchmarks/results/deepsea_su_large/logs/su/DeepSea-v0_size1[02]0_*/{best_model,DeepSea-v0}.zip
fi
