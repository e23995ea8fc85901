#!/usr/bin/env bash
# The README's held-out tables from what is committed, without training: evaluates the experts
# on the 1,000 held-out scenarios of `random` and `hard` (seeds 1,000,000–1,000,999;
# docs/results/expert/heldout_1000/) and of `quadrotor` and `field`
# (docs/results/expert/heldout_1000_{quadrotor,field}/), then aggregates the learned-policy
# tables from the committed models' evaluations on the same episodes (docs/results/learned/<model>/,
# written by baselines/eval_1000.sh for `random` and `hard`, by the training runs for
# `quadrotor` and `field`): docs/results/learned/summary.json (`random`),
# summary_hard.json (`hard`), summary_quadrotor.json and summary_field.json.
#
#   bash baselines/tables.sh
#   EVALUATE=0 bash baselines/tables.sh   # only the aggregation, from the committed expert rows
set -euo pipefail
cd "$(dirname "$0")/.."
EP=1000
OUT=docs/results/expert/heldout_1000
if [ "${EVALUATE:-1}" != "0" ]; then
  for p in pso-mpc pso-mpc-legacy pso-mpc-paper no-prediction no-pso repulsion random; do
    swarm-env evaluate --policy "$p" --scenario random --episodes "$EP" --quiet --out "$OUT" >/dev/null
  done
  for p in pso-mpc pso-mpc-legacy; do
    swarm-env evaluate --policy "$p" --scenario hard --episodes "$EP" --quiet --out "$OUT" >/dev/null
  done
  for s in quadrotor field; do
    for p in pso-mpc pso-mpc-paper; do
      swarm-env evaluate --policy "$p" --scenario "$s" --episodes "$EP" --quiet \
        --out "docs/results/expert/heldout_1000_$s" >/dev/null
    done
  done
fi

R="random_${EP}ep_seed1000000"
H="hard_${EP}ep_seed1000000"
# Every learned row, shielded or not: the 1,000 held-out episodes per run of
# baselines/eval_1000.sh or of the training run's own final evaluation.
L=docs/results/learned
python3 baselines/aggregate.py \
  "adaptive expert (\`pso-mpc\`)=$OUT/eval_pso-mpc_$R.json" \
  "legacy adaptive expert (\`pso-mpc-legacy\`, the residual's base)=$OUT/eval_pso-mpc-legacy_$R.json" \
  "paper expert (\`pso-mpc-paper\`)=$OUT/eval_pso-mpc-paper_$R.json" \
  "repulsion-only=$OUT/eval_repulsion_$R.json" \
  "random=$OUT/eval_random_$R.json" \
  "PPO (shared critic)=$L/ppo_s[0-9]*/eval_ppo_s?_$R.json" \
  "PPO, 3 M steps=$L/ppo_3m_s*/eval_ppo_3m_s?_$R.json" \
  "PPO, 6 M steps=$L/ppo_6m_s*/eval_ppo_6m_s?_$R.json" \
  "PPO, training reward margin 3 m=$L/ppo_margin3_s*/eval_ppo_margin3_s?_$R.json" \
  "PPO, margin 3 m, 6 M steps, decayed learning rate, selected on validation=$L/ppo_select_s*/eval_ppo_select.json" \
  "PPO, margin 3 m, 6 M steps, decayed learning rate, selected on validation in two stages=$L/ppo_select_top4_s*/eval_ppo_select_top4.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, selected on validation=$L/ppo_select12_s*/eval_ppo_select12.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, selected on validation in two stages=$L/ppo_select12_top4_s*/eval_ppo_select12_top4.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, selected on validation in two stages=$L/ppo_fast12_top4_s*/eval_ppo_fast12_top4.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, minibatches of 8,192 rows (32 worlds × 64 steps per rollout), selected on validation in two stages=$L/ppo_fast12_b8192_top4_s*/eval_ppo_fast12_b8192_top4.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, the last 4 observations stacked, selected on validation in two stages=$L/ppo_fast12_stack4_top4_s*/eval_ppo_fast12_stack4_top4.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, obstacle curriculum (4 M steps on fewer, slower obstacles first), selected on validation in two stages=$L/ppo_fast12_curriculum_top4_s*/eval_ppo_fast12_curriculum_top4.json" \
  "student of a privileged PPO teacher (DAgger on its own states; reads its observation only)=$L/ppo_student_s*/eval_ppo_student.json" \
  "privileged PPO teacher (reads the global state: true obstacle states; not standalone)=$L/ppo_privileged_top4_s*/eval_ppo_privileged_top4.json" \
  "MAPPO (centralised critic)=$L/mappo_s*/eval_mappo_s?_$R.json" \
  "DAgger=$L/dagger_s*/eval_dagger_s?_$R.json" \
  "residual PPO over \`pso-mpc-legacy\`=$L/residual_ppo_s*/eval_residual_ppo_s?_$R.json" \
  "residual PPO over a pinned adaptive-expert config (\`residual_ppo_v2\`)=$L/residual_ppo_v2_s*/eval_residual_ppo_v2_s?_$R.json" \
  "BenchMARL MAPPO (masked losses)=$L/benchmarl_mappo_s*/eval_benchmarl_mappo_s?_$R.json" \
  "BenchMARL IPPO (masked losses)=$L/benchmarl_ippo_s*/eval_benchmarl_ippo_s?_$R.json" \
  "BenchMARL MASAC (masked losses)=$L/benchmarl_masac_s*/eval_benchmarl_masac_s?_$R.json" \
  "PPO + shield=$L/ppo_s[0-9]*/eval_ppo_s?_shielded_$R.json" \
  "PPO, training reward margin 3 m + shield=$L/ppo_margin3_s*/eval_ppo_margin3_s?_shielded_$R.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, selected on validation in two stages + shield=$L/ppo_fast12_top4_s*/eval_ppo_fast12_top4_s?_shielded_$R.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, minibatches of 8,192 rows (32 worlds × 64 steps per rollout), selected on validation in two stages + shield=$L/ppo_fast12_b8192_top4_s*/eval_ppo_fast12_b8192_top4_s?_shielded_$R.json" \
  "MAPPO + shield=$L/mappo_s*/eval_mappo_s?_shielded_$R.json" \
  "DAgger + shield=$L/dagger_s*/eval_dagger_s?_shielded_$R.json" \
  "residual PPO over \`pso-mpc-legacy\` + shield=$L/residual_ppo_s*/eval_residual_ppo_s?_shielded_$R.json" \
  "residual PPO over a pinned adaptive-expert config (\`residual_ppo_v2\`) + shield=$L/residual_ppo_v2_s*/eval_residual_ppo_v2_s?_shielded_$R.json" \
  --json docs/results/learned/summary.json
python3 baselines/aggregate.py \
  "adaptive expert (\`pso-mpc\`)=$OUT/eval_pso-mpc_$H.json" \
  "legacy adaptive expert (\`pso-mpc-legacy\`)=$OUT/eval_pso-mpc-legacy_$H.json" \
  "PPO=$L/ppo_s[0-9]*/eval_ppo_s?_$H.json" \
  "PPO, training reward margin 3 m=$L/ppo_margin3_s*/eval_ppo_margin3_s?_$H.json" \
  "PPO, margin 3 m, 6 M steps, decayed learning rate, selected on validation=$L/ppo_select_s*/eval_ppo_select_s?_$H.json" \
  "PPO, margin 3 m, 6 M steps, decayed learning rate, selected on validation in two stages=$L/ppo_select_top4_s*/eval_ppo_select_top4_s?_$H.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, selected on validation=$L/ppo_select12_s*/eval_ppo_select12_s?_$H.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, selected on validation in two stages=$L/ppo_select12_top4_s*/eval_ppo_select12_top4_s?_$H.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, selected on validation in two stages=$L/ppo_fast12_top4_s*/eval_ppo_fast12_top4_s?_$H.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, minibatches of 8,192 rows (32 worlds × 64 steps per rollout), selected on validation in two stages=$L/ppo_fast12_b8192_top4_s*/eval_ppo_fast12_b8192_top4_s?_$H.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, the last 4 observations stacked, selected on validation in two stages=$L/ppo_fast12_stack4_top4_s*/eval_ppo_fast12_stack4_top4_s?_$H.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, obstacle curriculum (4 M steps on fewer, slower obstacles first), selected on validation in two stages=$L/ppo_fast12_curriculum_top4_s*/eval_ppo_fast12_curriculum_top4_s?_$H.json" \
  "student of a privileged PPO teacher (DAgger on its own states; reads its observation only)=$L/ppo_student_s*/eval_ppo_student_s?_$H.json" \
  "MAPPO=$L/mappo_s*/eval_mappo_s?_$H.json" \
  "residual PPO over \`pso-mpc-legacy\`=$L/residual_ppo_s*/eval_residual_ppo_s?_$H.json" \
  "PPO + shield=$L/ppo_s[0-9]*/eval_ppo_s?_shielded_$H.json" \
  "PPO, training reward margin 3 m + shield=$L/ppo_margin3_s*/eval_ppo_margin3_s?_shielded_$H.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, selected on validation in two stages + shield=$L/ppo_fast12_top4_s*/eval_ppo_fast12_top4_s?_shielded_$H.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, minibatches of 8,192 rows (32 worlds × 64 steps per rollout), selected on validation in two stages + shield=$L/ppo_fast12_b8192_top4_s*/eval_ppo_fast12_b8192_top4_s?_shielded_$H.json" \
  "MAPPO + shield=$L/mappo_s*/eval_mappo_s?_shielded_$H.json" \
  "residual PPO over \`pso-mpc-legacy\` + shield=$L/residual_ppo_s*/eval_residual_ppo_s?_shielded_$H.json" \
  "PPO trained on hard=$L/ppo_hard_s*/eval_ppo_hard_s?_$H.json" \
  "PPO trained on hard, reward margin 3 m=$L/ppo_hard_margin3_s*/eval_ppo_hard_margin3_s?_$H.json" \
  "PPO trained on hard + shield=$L/ppo_hard_s*/eval_ppo_hard_s?_shielded_$H.json" \
  "PPO trained on hard, reward margin 3 m + shield=$L/ppo_hard_margin3_s*/eval_ppo_hard_margin3_s?_shielded_$H.json" \
  --json docs/results/learned/summary_hard.json
Q=docs/results/expert/heldout_1000_quadrotor
python3 baselines/aggregate.py \
  "adaptive expert (\`pso-mpc\`)=$Q/eval_pso-mpc_quadrotor_1000ep_seed1000000.json" \
  "paper expert (\`pso-mpc-paper\`)=$Q/eval_pso-mpc-paper_quadrotor_1000ep_seed1000000.json" \
  "PPO, training reward margin 3 m (acceleration commands)=$L/ppo_quadrotor_margin3_s*/eval_ppo_quadrotor_margin3.json" \
  "PPO, training reward margin 3 m (body rates and thrust)=$L/ppo_quadrotor_rates_margin3_s*/eval_ppo_quadrotor_rates_margin3.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, selected on validation in two stages (acceleration commands)=$L/ppo_quadrotor_select12_top4_s*/eval_ppo_quadrotor_select12_top4.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, selected on validation in two stages (acceleration commands)=$L/ppo_quadrotor_fast12_top4_s*/eval_ppo_quadrotor_fast12_top4.json" \
  --json docs/results/learned/summary_quadrotor.json
F=docs/results/expert/heldout_1000_field
python3 baselines/aggregate.py \
  "adaptive expert (\`pso-mpc\`)=$F/eval_pso-mpc_field_1000ep_seed1000000.json" \
  "paper expert (\`pso-mpc-paper\`)=$F/eval_pso-mpc-paper_field_1000ep_seed1000000.json" \
  "PPO, training reward margin 3 m=$L/ppo_field_margin3_s*/eval_ppo_field_margin3.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, selected on validation in two stages=$L/ppo_field_select12_top4_s*/eval_ppo_field_select12_top4.json" \
  "PPO, margin 3 m, 12 M steps, decayed learning rate, ReLU, 2 epochs per update, selected on validation in two stages (trained on SwarmField-v0)=$L/ppo_field_fast12_top4_s*/eval_ppo_field_fast12_top4_s?_field_1000ep_seed1000000.json" \
  --json docs/results/learned/summary_field.json
