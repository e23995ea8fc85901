#!/usr/bin/env bash
# Held-out `hard` evaluation of the committed models trained on `random` (3 obstacle slots;
# `hard` has 5): each sees the 3 nearest visible obstacle estimates (--obstacle-slots nearest,
# swarm_env.integrations.policy_runner.NearestObstacles), unshielded and shielded, on seeds 1,000,000–1,000,099,
# then the experts on the same seeds and the aggregate tables (baselines/tables.sh). A quick
# check: the tables read baselines/eval_1000.sh's 1,000 episodes per model.
#
#   bash baselines/eval_hard.sh                      # PPO, PPO margin 3 m, MAPPO, residual PPO × seeds 0 1 2
#   MODELS="ppo_s0" bash baselines/eval_hard.sh
set -euo pipefail
cd "$(dirname "$0")/.."
MODELS=${MODELS:-"ppo_s0 ppo_s1 ppo_s2 ppo_margin3_s0 ppo_margin3_s1 ppo_margin3_s2 mappo_s0 mappo_s1 mappo_s2 residual_ppo_s0 residual_ppo_s1 residual_ppo_s2"}
EP=${EPISODES:-100}
for shield in "" "--shield"; do
  for m in $MODELS; do
    swarm-env evaluate --policy "sb3:models/$m.zip" --scenario hard --episodes "$EP" --obstacle-slots nearest \
      $shield --quiet --out "docs/results/learned/$m"
  done
done
# The experts and the aggregate tables (the unshielded rows come from baselines/eval_1000.sh).
bash baselines/tables.sh
