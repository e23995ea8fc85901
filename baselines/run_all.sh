#!/usr/bin/env bash
# Reproduces the README's learned-policy results (evaluation protocol of swarm_env.protocol):
# every method is trained with 3 training seeds (worlds keyed seed·10000 + e), evaluated by its
# training run on held-out random scenarios (seeds 1,000,000+: the first 100, unshielded and
# shielded, or 1,000 where the method says --eval-episodes 1000; baselines/eval_1000.sh then
# gives every model the README's 1,000), and aggregated as mean ± 95 % t-interval over the seeds
# (ppo_select and ppo_select12: chosen on validation scenarios, then 1,000 held-out episodes,
# unshielded; ppo_select_top4 and ppo_select12_top4 re-select those runs, so they run after them;
# the ppo_fast12_* methods run both selection stages in training; ppo_student distils the
# privileged teacher ppo_privileged_top4 of the same seed, so it runs after it).
#
#   bash baselines/run_all.sh                 # all methods, seeds 0 1 2 (≈ 4 h on 2 cores)
#   SEEDS="0" METHODS="dagger" bash baselines/run_all.sh
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/protocol}
SEEDS=${SEEDS:-"0 1 2"}
# dagger and residual use the legacy expert (pso-mpc-legacy), as the committed models did;
# residual_v2 is the residual over the current expert.
METHODS=${METHODS:-"ppo ppo_margin3 ppo_select ppo_select_top4 ppo_select12 ppo_select12_top4 ppo_fast12_top4 ppo_fast12_b8192_top4 ppo_fast12_stack4_top4 ppo_fast12_curriculum_top4 ppo_privileged_top4 ppo_student mappo dagger residual residual_v2"}
mkdir -p "$OUT"
for s in $SEEDS; do
  for m in $METHODS; do
    case $m in
      ppo) python3 baselines/train_ppo.py --conflict-features --timesteps 1500000 --worlds 16 --seed "$s" \
             --eval-shield --out "$OUT/ppo_s$s" --no-progress ;;
      ppo_select) python3 baselines/train_ppo.py --conflict-features --timesteps 6000000 --worlds 16 --seed "$s" \
             --reward obstacle_margin_m=3 --lr-schedule linear --select-every 1000000 --select-episodes 200 \
             --eval-episodes 1000 --name ppo_select --out "$OUT/ppo_select_s$s" --no-progress ;;
      ppo_select12) python3 baselines/train_ppo.py --conflict-features --timesteps 12000000 --worlds 16 --seed "$s" \
             --reward obstacle_margin_m=3 --lr-schedule linear --select-every 1000000 --select-episodes 200 \
             --eval-episodes 1000 --name ppo_select12 --out "$OUT/ppo_select12_s$s" --no-progress ;;
      ppo_select_top4) python3 baselines/select_final.py --run "$OUT/ppo_select_s$s" --from ppo_select \
             --name ppo_select_top4 --top 4 --episodes 1000 --eval-episodes 1000 --no-progress ;;
      ppo_select12_top4) python3 baselines/select_final.py --run "$OUT/ppo_select12_s$s" --from ppo_select12 \
             --name ppo_select12_top4 --top 4 --episodes 1000 --eval-episodes 1000 --no-progress ;;
      ppo_fast12_top4) python3 baselines/train_ppo.py --conflict-features --timesteps 12000000 --worlds 16 --seed "$s" \
             --reward obstacle_margin_m=3 --lr-schedule linear --activation relu --n-epochs 2 \
             --select-every 1000000 --select-episodes 200 --select-final-top 4 --select-final-episodes 1000 \
             --eval-episodes 1000 --name ppo_fast12_top4 --out "$OUT/ppo_fast12_top4_s$s" --no-progress ;;
      ppo_fast12_b8192_top4) python3 baselines/train_ppo.py --conflict-features --timesteps 12000000 --worlds 32 --n-steps 64 \
             --batch-size 8192 --seed "$s" --reward obstacle_margin_m=3 --lr-schedule linear --activation relu --n-epochs 2 \
             --select-every 1000000 --select-episodes 200 --select-final-top 4 --select-final-episodes 1000 \
             --eval-episodes 1000 --name ppo_fast12_b8192_top4 --out "$OUT/ppo_fast12_b8192_top4_s$s" --no-progress ;;
      ppo_fast12_stack4_top4) python3 baselines/train_ppo.py --conflict-features --timesteps 12000000 --worlds 16 \
             --seed "$s" --reward obstacle_margin_m=3 --lr-schedule linear --activation relu --n-epochs 2 --frame-stack 4 \
             --select-every 1000000 --select-episodes 200 --select-final-top 4 --select-final-episodes 1000 \
             --eval-episodes 1000 --name ppo_fast12_stack4_top4 --out "$OUT/ppo_fast12_stack4_top4_s$s" --no-progress ;;
      ppo_fast12_curriculum_top4) python3 baselines/train_ppo.py --conflict-features --timesteps 12000000 --worlds 16 \
             --seed "$s" --reward obstacle_margin_m=3 --lr-schedule linear --activation relu --n-epochs 2 \
             --curriculum 2e6:obstacles.count=1:1,obstacles.speed_mps=3:6 \
             --curriculum 2e6:obstacles.count=1:2,obstacles.speed_mps=3:8 \
             --select-every 1000000 --select-episodes 200 --select-final-top 4 --select-final-episodes 1000 \
             --eval-episodes 1000 --name ppo_fast12_curriculum_top4 --out "$OUT/ppo_fast12_curriculum_top4_s$s" --no-progress ;;
      ppo_privileged_top4) python3 baselines/train_ppo.py --privileged --conflict-features --timesteps 12000000 --worlds 16 \
             --seed "$s" --reward obstacle_margin_m=3 --lr-schedule linear --activation relu --n-epochs 2 \
             --select-every 1000000 --select-episodes 200 --select-final-top 4 --select-final-episodes 1000 \
             --eval-episodes 1000 --name ppo_privileged_top4 --out "$OUT/ppo_privileged_top4_s$s" --no-progress ;;
      ppo_student) python3 baselines/train_dagger.py --teacher "$OUT/ppo_privileged_top4_s$s/ppo_privileged_top4.zip" \
             --conflict-features --seed "$s" --worlds 16 --rounds 16 --round-steps 960 --fit-steps 1500 --batch-size 4096 \
             --activation relu --eval-episodes 1000 --name ppo_student --out "$OUT/ppo_student_s$s" --no-progress ;;
      ppo_margin3) python3 baselines/train_ppo.py --conflict-features --reward obstacle_margin_m=3 --timesteps 3000000 \
             --worlds 16 --seed "$s" --eval-shield --name ppo_margin3 --out "$OUT/ppo_margin3_s$s" --no-progress ;;
      mappo) python3 baselines/train_ppo.py --critic state --conflict-features --timesteps 1500000 --worlds 16 \
             --seed "$s" --eval-shield --out "$OUT/mappo_s$s" --no-progress ;;
      dagger) python3 baselines/train_dagger.py --conflict-features --rounds 10 --round-steps 240 --val-steps 240 \
             --worlds 16 --val-worlds 4 --fit-steps 500 --net 256 256 --batch-size 2048 --seed "$s" --eval-shield \
             --expert pso-mpc-legacy --out "$OUT/dagger_s$s" --no-progress ;;
      residual) python3 baselines/train_ppo.py --residual pso-mpc-legacy --residual-scale 0.3 --conflict-features \
             --timesteps 500000 --worlds 16 --seed "$s" --eval-shield --out "$OUT/residual_s$s" --no-progress ;;
      residual_v2) python3 baselines/train_ppo.py --residual pso-mpc --residual-scale 0.3 --conflict-features \
             --timesteps 500000 --worlds 16 --seed "$s" --eval-shield --name residual_ppo_v2 \
             --out "$OUT/residual_v2_s$s" --no-progress ;;
      *) echo "unknown method $m" >&2; exit 2 ;;
    esac
  done
done
python3 baselines/aggregate.py \
  "PPO=$OUT/ppo_s[0-9]*/eval_ppo.json" "PPO, training reward margin 3 m=$OUT/ppo_margin3_s*/eval_ppo_margin3.json" "MAPPO=$OUT/mappo_s*/eval_mappo.json" \
  "PPO, margin 3 m, 6 M steps, selected on validation=$OUT/ppo_select_s*/eval_ppo_select.json" \
  "PPO, margin 3 m, 12 M steps, selected on validation=$OUT/ppo_select12_s*/eval_ppo_select12.json" \
  "PPO, margin 3 m, 6 M steps, selected on validation in two stages=$OUT/ppo_select_top4_s*/eval_ppo_select_top4.json" \
  "PPO, margin 3 m, 12 M steps, selected on validation in two stages=$OUT/ppo_select12_top4_s*/eval_ppo_select12_top4.json" \
  "PPO, margin 3 m, 12 M steps, ReLU, 2 epochs per update, selected on validation in two stages=$OUT/ppo_fast12_top4_s*/eval_ppo_fast12_top4.json" \
  "PPO, the same with 8,192-row minibatches (32 worlds × 64 steps per rollout)=$OUT/ppo_fast12_b8192_top4_s*/eval_ppo_fast12_b8192_top4.json" \
  "PPO, the same with the last 4 observations stacked=$OUT/ppo_fast12_stack4_top4_s*/eval_ppo_fast12_stack4_top4.json" \
  "PPO, the same after an obstacle curriculum=$OUT/ppo_fast12_curriculum_top4_s*/eval_ppo_fast12_curriculum_top4.json" \
  "privileged PPO teacher (reads the global state; not standalone)=$OUT/ppo_privileged_top4_s*/eval_ppo_privileged_top4.json" \
  "student of the privileged teacher=$OUT/ppo_student_s*/eval_ppo_student.json" \
  "DAgger=$OUT/dagger_s*/eval_dagger.json" "residual PPO=$OUT/residual_s*/eval_residual_ppo.json" \
  "PPO + shield=$OUT/ppo_s*/eval_ppo_shielded.json" "MAPPO + shield=$OUT/mappo_s*/eval_mappo_shielded.json" \
  "DAgger + shield=$OUT/dagger_s*/eval_dagger_shielded.json" \
  "residual PPO + shield=$OUT/residual_s*/eval_residual_ppo_shielded.json" \
  "residual PPO over the current expert=$OUT/residual_v2_s*/eval_residual_ppo_v2.json" \
  "residual PPO over the current expert + shield=$OUT/residual_v2_s*/eval_residual_ppo_v2_shielded.json" \
  --json "$OUT/learned_summary.json"
