#!/usr/bin/env bash
# Every committed model, once, on 1,000 held-out episodes of its preset (seeds
# 1,000,000–1,000,999), and the experts on the same episodes: the rows behind the
# learned-policy tables (baselines/tables.sh).
#
#   `random`: every SB3 model trained on `random` (ppo_select*_s*: its training run's own 1,000),
#             unshielded and (the table's shielded rows, SHIELDED) with the safety shield, and
#             the BenchMARL policies;
#   `hard`:   the `random` models through --obstacle-slots nearest (shielded: HARD_SHIELDED),
#             and the models trained on `hard`, unshielded and shielded;
#   RLlib:    the committed checkpoints on `random` (needs a venv with ray[rllib]).
#
# Outputs: docs/results/learned/<model>_s<S>/eval_<model>_s<S>[_shielded]_<preset>_1000ep_seed1000000.{csv,json}
# and docs/results/expert/heldout_1000/. An evaluation whose JSON exists is skipped (the script
# resumes; delete a file to redo it). Held-out seeds are evaluated once per model: never select
# or tune on these files.
#
#   bash baselines/eval_1000.sh            # every row
#   SHIELD=0 bash baselines/eval_1000.sh   # without the shielded rows (the shield's QPs are most of the cost)
set -euo pipefail
cd "$(dirname "$0")/.."
EP=1000
SEED=1000000
L=docs/results/learned
X=docs/results/expert/heldout_1000

# ev NAME PRESET OUT-DIR evaluate-args...: one evaluation, unless its JSON is there.
ev() {
  local name=$1 preset=$2 out=$3
  shift 3
  if [ -f "$out/eval_${name}_${preset}_${EP}ep_seed${SEED}.json" ]; then
    return 0
  fi
  echo "evaluate $name on $preset" >&2
  "${SWARM_ENV:-swarm-env}" evaluate --scenario "$preset" --episodes "$EP" --seed "$SEED" --quiet --out "$out" "$@" \
    >/dev/null
}

for p in pso-mpc pso-mpc-legacy pso-mpc-paper no-prediction no-pso repulsion random; do
  ev "$p" random "$X" --policy "$p"
done
for p in pso-mpc pso-mpc-legacy; do
  ev "$p" hard "$X" --policy "$p"
done

RANDOM_MODELS="ppo ppo_3m ppo_6m ppo_margin3 mappo dagger residual_ppo residual_ppo_v2"
SHIELDED="ppo ppo_margin3 ppo_fast12_top4 ppo_fast12_b8192_top4 mappo dagger residual_ppo residual_ppo_v2"
HARD_NEAREST=${HARD_NEAREST:-"ppo ppo_margin3 ppo_select ppo_select_top4 ppo_select12 ppo_select12_top4 ppo_fast12_top4 ppo_fast12_b8192_top4 ppo_fast12_stack4_top4 ppo_fast12_curriculum_top4 ppo_student mappo residual_ppo"}
HARD_SHIELDED=${HARD_SHIELDED:-"ppo ppo_margin3 ppo_fast12_top4 ppo_fast12_b8192_top4 mappo residual_ppo"}
HARD_TRAINED="ppo_hard ppo_hard_margin3"
for s in 0 1 2; do
  for m in $RANDOM_MODELS; do
    ev "${m}_s$s" random "$L/${m}_s$s" --policy "sb3:models/${m}_s$s.zip"
  done
  for m in $HARD_TRAINED; do
    ev "${m}_s$s" hard "$L/${m}_s$s" --policy "sb3:models/${m}_s$s.zip"
  done
  for m in $HARD_NEAREST; do
    ev "${m}_s$s" hard "$L/${m}_s$s" --policy "sb3:models/${m}_s$s.zip" --obstacle-slots nearest
  done
done
for s in 0 1 2; do
  for a in mappo ippo masac; do
    ev "benchmarl_${a}_s$s" random "$L/benchmarl_${a}_s$s" --policy "benchmarl:models/benchmarl_${a}_s$s.pt"
  done
done
# The RLlib checkpoints, through the swarm-env of the venv that has Ray (scripts/test.sh's
# .venv-rllib; RLLIB_SWARM_ENV overrides). The half-way checkpoint is kept for seed 0 only.
RLLIB_SWARM_ENV=${RLLIB_SWARM_ENV:-.venv-rllib/bin/swarm-env}
if [ -x "$RLLIB_SWARM_ENV" ]; then
  for m in rllib_s0 rllib_3m_s0 rllib_3m_s1 rllib_3m_s2; do
    SWARM_ENV=$RLLIB_SWARM_ENV ev "$m" random "$L/$m" --policy "rllib:models/$m"
  done
else
  echo "skipping the RLlib rows: no $RLLIB_SWARM_ENV (set RLLIB_SWARM_ENV to a swarm-env with ray[rllib])" >&2
fi
if [ "${SHIELD:-1}" = "0" ]; then
  exit 0
fi
for s in 0 1 2; do
  for m in $SHIELDED; do
    ev "${m}_s${s}_shielded" random "$L/${m}_s$s" --policy "sb3:models/${m}_s$s.zip" --shield
  done
  for m in $HARD_TRAINED; do
    ev "${m}_s${s}_shielded" hard "$L/${m}_s$s" --policy "sb3:models/${m}_s$s.zip" --shield
  done
  for m in $HARD_SHIELDED; do
    ev "${m}_s${s}_shielded" hard "$L/${m}_s$s" --policy "sb3:models/${m}_s$s.zip" --obstacle-slots nearest --shield
  done
done
