#!/usr/bin/env bash
# Atari 100k, the eight games: BDQN and DQN 3 seeds, SU 1 seed (then more where the CPU allows), the presets of
# hyperparams/atari100k, two runs at a time (BDQN and DQN of one game and seed side by side), then each final model's
# 100 games and the report. Resumable: finished runs (their result.json, committed) are skipped; a run killed before
# it finished starts afresh (its replay does not leave the machine). Run from the repository root.
set -euo pipefail
OUT=benchmarks/results/atari100k
GAMES=(AlienNoFrameskip-v4 BoxingNoFrameskip-v4 BreakoutNoFrameskip-v4 FreewayNoFrameskip-v4
       FrostbiteNoFrameskip-v4 MsPacmanNoFrameskip-v4 PongNoFrameskip-v4 QbertNoFrameskip-v4)
COMMON=(-n 100000 --eval-freq 50000 --eval-episodes 3 --conf-dir hyperparams/atari100k --out "$OUT" --jobs 2
        --num-threads 1)
for seed in 0 1 2; do
  OMP_NUM_THREADS=1 python -m sb3_bdqn.zoo.benchmark --algos bdqn dqn --envs "${GAMES[@]}" --seeds "$seed" "${COMMON[@]}"
  OMP_NUM_THREADS=1 python benchmarks/atari100k.py evaluate "$OUT" --episodes 100 --jobs 2
done
OMP_NUM_THREADS=1 python -m sb3_bdqn.zoo.benchmark --algos su --envs "${GAMES[@]}" --seeds 0 "${COMMON[@]}"
OMP_NUM_THREADS=1 python benchmarks/atari100k.py evaluate "$OUT" --episodes 100 --jobs 2
python benchmarks/atari100k.py report "$OUT" | tee "$OUT/report.md"
