#!/usr/bin/env bash
# SU on MinAtar SpaceInvaders with the Atari code's losses (Huber reward loss, phi trained by the successor-feature
# loss: reward_loss='huber' detach_reward_features=False), otherwise SU's MinAtar preset, under the MinAtar protocol of ../minatar_control/run.sh
# (5e5 steps, seeds 0 1 2, evaluated every 5e4 steps over 10 episodes): compare with
# ../minatar_control/summary.md (SU preset, BDQN, DQN). Resumable. Run from the repository root:
#   nohup bash benchmarks/results/su_atari_losses/run.sh > benchmarks/results/su_atari_losses/run.log 2>&1 &
set -euo pipefail
PY=${PYTHON:-.venv/bin/python}
OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 "$PY" -m sb3_bdqn.zoo.benchmark --algos su --envs ${ENVS:-MinAtar/SpaceInvaders-v1} \
  -n 500000 --seeds 0 1 2 --eval-freq 50000 --eval-episodes 10 --jobs "${JOBS:-2}" --num-threads 1 \
  --out benchmarks/results/su_atari_losses -- --hyperparams "reward_loss:'huber'" detach_reward_features:False
