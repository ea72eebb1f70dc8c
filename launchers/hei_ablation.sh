#!/usr/bin/env bash
# HEI reward ablation (paper Fig. "response", App. "Alternative HEI rewards"): train one generator
# with the exo per reward (hei = resistance minimisation, assist = assist maximisation, none) and
# seed, roll each out at (kappa, dt) = (8 Nm, 0.25 s) across walking speeds, and report RMS assist
# moment, mean assistive and resistive power vs speed per reward (hei_vs_speed.png) with the
# training curves.
#   launchers/hei_ablation.sh [--quick] [--cluster slurm] [--wandb] [--dry-run]
# Stages: train -> rollout (one job per generator) -> report.

source "$(dirname "${BASH_SOURCE[0]}")/_common.sh"
EXPERIMENT=hei_ablation
parse_args "$@"

REWARDS=(hei assist none)
if ((QUICK)); then
    PRESET=quick SEEDS="${SEEDS:-0}"
    # stride = cadence ratio r gives 1.218 r^2 m/s: 0.75, 1.05, 1.35 m/s
    RATIOS=(0.785 0.928 1.053)
    ROLLOUT=(rollout.skip_cycles=2 rollout.n_cycles=3)
else
    PRESET=paper_exo SEEDS="${SEEDS:-0,1}"
    RATIOS=(0.785 0.860 0.928 0.993 1.053 1.110)  # 0.75 ... 1.5 m/s in steps of 0.15
    ROLLOUT=()
fi
SAMPLES="samples=["
for r in "${RATIOS[@]}"; do
    SAMPLES+="{stride_ratio: $r, cadence_ratio: $r, kappa: 8.0, delay: 0.25},"
done
SAMPLES="${SAMPLES%,}]"

GENERATORS=()
IFS=, read -r -a SEED_LIST <<<"$SEEDS"
for reward in "${REWARDS[@]}"; do
    for seed in "${SEED_LIST[@]}"; do
        GENERATORS+=("$(stage_dir train)/${reward}_seed${seed}/generator.pt")
    done
done

multirun train train.py "experiment=$PRESET" exo=gems "reward=$(join "${REWARDS[@]}")" "seed=$SEEDS" \
    'hydra.sweep.subdir=${hydra.runtime.choices.reward}_seed${seed}'
multirun rollout rollout.py "generator=$(join "${GENERATORS[@]}")" "$SAMPLES" video.enabled=false "${ROLLOUT[@]}"
single report report.py "sweeps=[$(stage_dir train),$(stage_dir rollout)]" "label_by=[reward]"
finish
