#!/usr/bin/env bash
# Held-out `hard` evaluation of the committed models trained on `random` (3 obstacle slots;
# `hard` has 5): each sees the 3 nearest visible obstacle estimates (--obstacle-slots nearest,
# swarm_env.policy_runner.ObstacleSlots), unshielded and shielded, on seeds 1,000,000–1,000,099,
# next to the adaptive expert on the same seeds; then the aggregate table.
#
#   bash baselines/eval_hard.sh                      # PPO, MAPPO, residual PPO × seeds 0 1 2
#   MODELS="ppo_s0" bash baselines/eval_hard.sh
set -euo pipefail
cd "$(dirname "$0")/.."
MODELS=${MODELS:-"ppo_s0 ppo_s1 ppo_s2 mappo_s0 mappo_s1 mappo_s2 residual_ppo_s0 residual_ppo_s1 residual_ppo_s2"}
EP=${EPISODES:-100}
swarm-env evaluate --policy pso-mpc --scenario hard --episodes "$EP" --quiet --out docs/results/heldout
for shield in "" "--shield"; do
  for m in $MODELS; do
    swarm-env evaluate --policy "sb3:models/$m.zip" --scenario hard --episodes "$EP" --obstacle-slots nearest \
      $shield --quiet --out "docs/results/learned/$m"
  done
done
H="hard_${EP}ep_seed1000000"
python3 baselines/aggregate.py \
  "adaptive expert (pso-mpc)=docs/results/heldout/eval_pso-mpc_$H.json" \
  "PPO=docs/results/learned/ppo_s*/eval_ppo_s?_$H.json" \
  "MAPPO=docs/results/learned/mappo_s*/eval_mappo_s?_$H.json" \
  "residual PPO=docs/results/learned/residual_ppo_s*/eval_residual_ppo_s?_$H.json" \
  "PPO + shield=docs/results/learned/ppo_s*/eval_ppo_s?_shielded_$H.json" \
  "MAPPO + shield=docs/results/learned/mappo_s*/eval_mappo_s?_shielded_$H.json" \
  "residual PPO + shield=docs/results/learned/residual_ppo_s*/eval_residual_ppo_s?_shielded_$H.json" \
  --json docs/results/learned_hard_summary.json
