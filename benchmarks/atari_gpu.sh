#!/usr/bin/env bash
# Atari on one GPU, inside a single 10-minute call: BDQN and DQN side by side on PongNoFrameskip-v4
# (both through train.py, i.e. rl-zoo3 with the `atari` presets), then a report of env steps/s,
# gradient steps/s and the episode returns so far (benchmarks/atari_report.py).
#
#   bash benchmarks/atari_gpu.sh                          # defaults: 420 s per algorithm, both at once
#   SECONDS_PER_RUN=60 DEVICE=cpu EXTRA_PARAMS="buffer_size:50000" bash benchmarks/atari_gpu.sh
#                                                         # miniature check without a GPU (1M frames need ~27 GB RAM)
#
# BDQN uses hyperparams/bdqn.yml's `atari` preset, DQN the zoo's. Both keep their settings except learning_starts (20k instead of 50k, so that training starts
# inside the window). The full-scale, paper-length command (a multi-day run on one GPU) is:
#   python train.py --algo bdqn --env PongNoFrameskip-v4 --device cuda -n 10000000 --eval-freq 250000 \
#       --eval-episodes 10 --save-freq 1000000 -f logs/atari
#   python train.py --algo dqn  --env PongNoFrameskip-v4 --device cuda -n 10000000 --eval-freq 250000 \
#       --eval-episodes 10 --save-freq 1000000 -f logs/atari
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_PER_RUN=${SECONDS_PER_RUN:-420}
DEVICE=${DEVICE:-cuda}
ENV_ID=${ENV_ID:-PongNoFrameskip-v4}
RESULTS=${RESULTS:-${OUT:-runs}/atari_gpu}
PYTHON=${PYTHON:-python}
EXTRA_PARAMS=${EXTRA_PARAMS:-}
mkdir -p "$RESULTS"
for algo in bdqn dqn; do
  # SIGINT: the zoo catches KeyboardInterrupt and still saves the model and logs
  PYTHONUNBUFFERED=1 timeout --signal=INT --kill-after=60 "$SECONDS_PER_RUN" \
    "$PYTHON" train.py --algo "$algo" --env "$ENV_ID" --device "$DEVICE" --seed 0 -f "$RESULTS/logs" \
      --eval-freq -1 --log-interval 1 --verbose 1 -params learning_starts:20000 $EXTRA_PARAMS \
      >"$RESULTS/$algo.log" 2>&1 &
done
wait || true
"$PYTHON" benchmarks/atari_report.py "$RESULTS" | tee "$RESULTS/report.md"
