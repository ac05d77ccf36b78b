#!/usr/bin/env bash
# BDQN on Deep Sea with a fixed random prior torso added to its features (policy_kwargs prior_scale). The scale is
# chosen at N = 10 on tuning seeds 100-105 (most runs that count for bsuite's score, then the deepest mean diagonal
# depth before solving), then run on the sweep of run.sh: N = 10, 20, 30, 3000 episodes each, seeds 0-2.
# Resumable: finished runs are skipped. Run from the repository root.
set -euo pipefail
OUT=benchmarks/results/deepsea_bdqn
COMMON=(--conf-dir benchmarks/hyperparams --jobs 1 --num-threads 1)
TORSO="net_arch=[64, 64], optimizer_class=th.optim.Adam"
for scale in 0.0 1.0 3.0 10.0 30.0; do
  OMP_NUM_THREADS=1 python -m sb3_bdqn.zoo.benchmark --algos bdqn --envs DeepSea-v0@size=10 -n 30000 \
    --seeds 100 101 102 103 104 105 --eval-episodes 1 "${COMMON[@]}" --out "$OUT/prior_tuning/p$scale" -- \
    -params "policy_kwargs:dict($TORSO, prior_scale=$scale)"
done
OMP_NUM_THREADS=1 python -m sb3_bdqn.zoo.benchmark --algos bdqn \
  --envs DeepSea-v0@size=10 DeepSea-v0@size=20 DeepSea-v0@size=30 -n 30000 60000 90000 --seeds 0 1 2 \
  "${COMMON[@]}" --eval-episodes 2 --out "$OUT/prior" -- -params "policy_kwargs:dict($TORSO, prior_scale=30.0)"
# the same code without the prior, N = 10, beside it
OMP_NUM_THREADS=1 python -m sb3_bdqn.zoo.benchmark --algos bdqn --envs DeepSea-v0@size=10 -n 30000 --seeds 0 1 2 \
  "${COMMON[@]}" --eval-episodes 2 --out "$OUT/prior_none" -- -params "policy_kwargs:dict($TORSO, prior_scale=0.0)"
python benchmarks/deepsea_scaling.py "$OUT/prior_tuning/p0.0" "$OUT/prior_tuning/p1.0" "$OUT/prior_tuning/p3.0" \
  "$OUT/prior_tuning/p10.0" "$OUT/prior_tuning/p30.0" --sizes 10
python benchmarks/deepsea_scaling.py "$OUT/prior" "$OUT/prior_none" --sizes 10 20 30
