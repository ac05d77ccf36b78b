#!/usr/bin/env bash
# How noisy is the MinAtar table's final evaluation (10 greedy episodes at 5e5 steps)? For SpaceInvaders and Seaquest,
# where BDQN's final IQM is below DQN's: each run's mean over its last K evaluations (aggregate_iqm.py
# --last-evaluations), and 100 fresh greedy episodes of each final model still on disk (action_gaps.py). DQN's
# SpaceInvaders runs are rerun first with the table's command (their models and evaluation logs were not kept; the
# reruns reproduce the table's final evaluations), and so are BDQN's with the paper's fixed noise variance
# (bdqn_fixed_variance/). Run from the repository root (about 75 min):
#   bash benchmarks/results/minatar_eval_noise/run.sh
set -euo pipefail
OUT=benchmarks/results/minatar_eval_noise
PY=${PYTHON:-.venv/bin/python}
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
"$PY" -m sb3_bdqn.zoo.benchmark --algos dqn --envs MinAtar/SpaceInvaders-v1 -n 500000 \
  --seeds 0 1 2 --eval-freq 50000 --eval-episodes 10 --jobs "${JOBS:-1}" --num-threads 1 --out "$OUT"
"$PY" -m sb3_bdqn.zoo.benchmark --algos bdqn --envs MinAtar/SpaceInvaders-v1 -n 500000 \
  --seeds 0 1 2 --eval-freq 50000 --eval-episodes 10 --jobs "${JOBS:-1}" --num-threads 1 --out "$OUT/bdqn_fixed_variance" \
  -- -params noise_variance:1.0
for K in 1 3 5 10; do
  "$PY" benchmarks/aggregate_iqm.py --out benchmarks/results/minatar_control "$OUT" --algos bdqn dqn \
    --envs MinAtar/SpaceInvaders-v1 MinAtar/Seaquest-v1 --per-env --last-evaluations "$K"
done > "$OUT/late_evaluations.txt"
for K in 1 3 5 10; do
  "$PY" benchmarks/aggregate_iqm.py --out "$OUT/bdqn_fixed_variance" "$OUT" --envs MinAtar/SpaceInvaders-v1 --per-env \
    --last-evaluations "$K"
done > "$OUT/late_evaluations_fixed_variance.txt"
"$PY" benchmarks/action_gaps.py --out "$OUT" --env MinAtar/SpaceInvaders-v1 --episodes 100 > "$OUT/greedy100_spaceinvaders_dqn.txt"
"$PY" benchmarks/action_gaps.py --out "$OUT/bdqn_fixed_variance" --env MinAtar/SpaceInvaders-v1 --episodes 100 \
  > "$OUT/greedy100_spaceinvaders_bdqn_fixed_variance.txt"
for ENV in SpaceInvaders Seaquest; do  # BDQN's models (the table's runs); SU's and DQN's were not kept
  "$PY" benchmarks/action_gaps.py --out benchmarks/results/minatar_control --env "MinAtar/$ENV-v1" --episodes 100 \
    | grep -v "no saved model" > "$OUT/greedy100_$(echo "$ENV" | tr A-Z a-z)_bdqn.txt"
done
