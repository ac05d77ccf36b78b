#!/usr/bin/env bash
# One CartPole-v1 configuration over seeds, one training process at a time per invocation, one torch thread, via the
# project's train.py (rl-zoo3's training: EvalCallback every N/10 steps, 10 deterministic episodes, eval env
# seeded with the run's seed). Logs: logs/cartpole_preset/<algo>-<config>[-<TAG>]/seed_<S>/ (zoo folder + tb/ + wall_s.txt).
# Usage: benchmarks/results/cartpole_preset/sweep.sh ALGO CONFIG N_TIMESTEPS SEED [SEED ...]
#   CONFIG = a file configs/<CONFIG>.yml (its CartPole-v1 section), or "default" for no --conf-file: the shipped
#   preset (train.py gives bdqn the project's hyperparams/bdqn.yml of CODE, dqn the zoo's own dqn.yml)
#   e.g. sweep.sh bdqn b1_budget1e5 100000 100 101 102 103 104
# CODE=DIR runs DIR/train.py (and so DIR/sb3_bdqn), e.g. a `git archive COMMIT` export, so that edits to the
# working tree during a sweep do not change the code under test; the commit is recorded in code.txt.
# TAG=name appends -name to the run folder (e.g. the same config with another code version).
set -euo pipefail
cd "$(dirname "$0")/../../.."
ROOT=$PWD
ALGO=$1; CONFIG=$2; N=$3; shift 3
HERE=$ROOT/benchmarks/results/cartpole_preset
CODE=${CODE:-$ROOT}
export OMP_NUM_THREADS=1
conf=()
if [ "$CONFIG" != default ]; then conf=(--conf-file "$HERE/configs/$CONFIG.yml"); fi
for seed in "$@"; do
  out=$ROOT/logs/cartpole_preset/$ALGO-$CONFIG${TAG:+-$TAG}/seed_$seed
  if [ -f "$out/wall_s.txt" ]; then echo "skip $out"; continue; fi
  rm -rf "$out"; mkdir -p "$out"
  if [ "$CODE" = "$ROOT" ]; then echo "working tree at HEAD $(git rev-parse HEAD) (uncommitted edits included)"; else echo "$CODE $(cat "$CODE/COMMIT")"; fi > "$out/code.txt"
  start=$(date +%s.%N)
  (cd "$CODE" && "$ROOT/.venv/bin/python" train.py --algo "$ALGO" --env CartPole-v1 --seed "$seed" -n "$N" --num-threads 1 \
    --eval-freq $((N / 10)) --eval-episodes 10 --log-interval -2 -f "$out" -tb "$out/tb" --verbose 0 \
    "${conf[@]}" > "$out/stdout.txt" 2> "$out/stderr.txt")
  end=$(date +%s.%N)
  echo "$end - $start" | bc > "$out/wall_s.txt"
  echo "done $out $(cat "$out/wall_s.txt") s"
done
