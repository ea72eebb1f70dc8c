#!/usr/bin/env bash
# Intra-muscular regulariser ablation (paper App. "Effect of IMR"): train with w_IMR = 0.1 (paper)
# and 0.0, then roll each generator out at the reference gait (no assistance) for the line-muscle
# activation profiles (activations_0.png per rollout job); the report draws mcn/loss_imr and the
# other training curves per w_IMR.
#   launchers/imr_ablation.sh [--quick] [--cluster slurm] [--wandb] [--dry-run]
# Stages: train -> rollout -> report.

source "$(dirname "${BASH_SOURCE[0]}")/_common.sh"
EXPERIMENT=imr_ablation
parse_args "$@"

W_IMR=(0.1 0.0)
if ((QUICK)); then
    PRESET=quick SEEDS="${SEEDS:-0}"
    ROLLOUT=(rollout.skip_cycles=2 rollout.n_cycles=3)
else
    PRESET=paper_exo SEEDS="${SEEDS:-0,1}"
    ROLLOUT=()
fi

GENERATORS=()
IFS=, read -r -a SEED_LIST <<<"$SEEDS"
for w in "${W_IMR[@]}"; do
    for seed in "${SEED_LIST[@]}"; do
        GENERATORS+=("$(stage_dir train)/w_imr${w}_seed${seed}/generator.pt")
    done
done

multirun train train.py "experiment=$PRESET" "mcn.w_imr=$(join "${W_IMR[@]}")" "seed=$SEEDS" \
    'hydra.sweep.subdir=w_imr${mcn.w_imr}_seed${seed}'
multirun rollout rollout.py "generator=$(join "${GENERATORS[@]}")" stride_ratio=1.0 cadence_ratio=1.0 kappa=0.0 delay=0.0 video.enabled=false \
    "${ROLLOUT[@]}"
single report report.py "sweeps=[$(stage_dir train),$(stage_dir rollout)]" "label_by=[mcn.w_imr]"
finish
