#!/usr/bin/env bash
# Reproduces the README's learned-policy results on this kind of machine (2 cores, ~1 hour):
# BC from the batched expert, PPO from scratch, BC → PPO, SAC; each evaluated on the same
# 100 random scenarios (seeds 0-99) as `swarm-env evaluate`.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs}
python3 baselines/train_bc.py  --demo-steps 3000 --epochs 30 --worlds 16 --out "$OUT/bc" --no-progress
python3 baselines/train_ppo.py --timesteps 25000000 --worlds 16 --out "$OUT/ppo" --no-progress
python3 baselines/train_ppo.py --timesteps 15000000 --worlds 16 --init-from "$OUT/bc/bc.zip" --lr 1e-4 --out "$OUT/bc_ppo" --no-progress
python3 baselines/train_sac.py --timesteps 600000 --worlds 4 --out "$OUT/sac" --no-progress
