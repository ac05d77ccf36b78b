#!/usr/bin/env bash
# Train the preset comparison of docs/results/minatar_control.md: BDQN (hyperparams/bdqn.yml) vs DQN (the zoo's dqn.yml, or the
# project's hyperparams/dqn.yml for MinAtar), 3 seeds each, one process at a time, one torch thread.
# Usage: benchmarks/run_presets.sh [ALGOS] [ENVS] [SEEDS]
#   e.g. benchmarks/run_presets.sh "bdqn dqn" "CartPole-v1 Acrobot-v1" "0 1 2"
# Then: python benchmarks/presets.py logs/presets
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${VIRTUAL_ENV:-}" ] && [ -f .venv/bin/activate ]; then . .venv/bin/activate; fi
ALGOS=${1:-"dqn bdqn"}
ENVS=${2:-"CartPole-v1 Acrobot-v1 MinAtar/Breakout-v1 MinAtar/SpaceInvaders-v1"}
SEEDS=${3:-"0 1 2"}
LOG_FOLDER=${LOG_FOLDER:-logs/presets}
export OMP_NUM_THREADS=1
budget() {
  case "$1" in
    CartPole-v1) echo 50000 ;;
    Acrobot-v1) echo 100000 ;;
    MinAtar/*) echo 100000 ;;
    *) echo "unknown env $1" >&2; exit 1 ;;
  esac
}
for env in $ENVS; do
  n=$(budget "$env")
  for algo in $ALGOS; do
    for seed in $SEEDS; do
      echo "== $algo $env seed $seed n $n"
      python train.py --algo "$algo" --env "$env" -n "$n" --seed "$seed" --num-threads 1 \
        --eval-freq $((n / 5)) --eval-episodes 10 --log-interval -2 -f "$LOG_FOLDER" --verbose 0 \
        > /dev/null
    done
  done
done
