#!/usr/bin/env bash
# HEI reward ablation (paper Fig. "response", App. "Alternative HEI rewards"): train one generator
# with the exo per reward (hei = resistance minimisation, assist = assist maximisation, none) and
# seed, roll each out at kappa 8 N m over delays 0.05-0.25 s at 2, 3, 4 and 5 km/h (commanded
# along the human step length / cadence relation, with kappa = 0 rows per speed: launchers/_exo_design.sh)
# from several start phases, and report per reward the RMS exo moment, mean assistive and
# resistive power against delay, their fold changes 0.05 -> 0.25 s and 0.15 -> 0.25 s beside the
# paper's numbers, and the CoT change at matched speed (hei_response.png|csv,
# hei_response_folds.csv, hei_response_paper.md; exoplore/analysis/hei_response.py), with the
# training curves.
#   launchers/hei_ablation.sh [--quick] [--cluster slurm] [--wandb] [--dry-run]
#   HEI_GENERATORS=models/healthy_gems/generator.pt,models/ablation_assist/generator.pt,... \
#     launchers/hei_ablation.sh --stages rollout,report   (the rollouts of given generators)
# Workstation form (a departure: fine-tunes instead of trainings from scratch): every reward's
# generator starts from one walker's checkpoint (init_from; the reward curriculum continues that
# clock, so its weights stay at their end values) and trains the same number of iterations, one
# seed; the walker's own simulation settings go in --set:
#   launchers/hei_ablation.sh --finetune models/training/walker/resume/ckpt_365.pt --iterations 200 \
#       --set 'assist=none mee=alpha_beta mee.alpha=3.0 mee.beta=1.0 env.pd_damping=tracking env.mirror_mcn=true'
# (the shipped three: models/healthy_gems, models/ablation_assist, models/ablation_none; the budget
# of 200 iterations measured with tools/hei_budget_probe.sh: docs/training.md sec. 9.1)
# Stages: train -> rollout (one job per generator and start phase) -> report.

source "$(dirname "${BASH_SOURCE[0]}")/_common.sh"
source "$(dirname "${BASH_SOURCE[0]}")/_exo_design.sh"
EXPERIMENT=hei_ablation
FINETUNE_OK=1
parse_args "$@"

REWARDS=(hei assist none)
PHASES=0.0,0.2,0.4,0.6,0.8
if [[ -n "$FINETUNE" ]]; then
    EXPERIMENT=hei_finetune PRESET=workstation SEEDS="${SEEDS:-0}"
    ROLLOUT=()
elif ((QUICK)); then
    PRESET=quick SEEDS="${SEEDS:-0}"
    HEI_RATIOS=("${HEI_RATIOS[0]}" "${HEI_RATIOS[2]}") HEI_DELAYS=(0.05 0.25) PHASES=0.0
    ROLLOUT=(rollout.skip_cycles=2 rollout.n_cycles=3)
else
    PRESET=paper_exo SEEDS="${SEEDS:-0,1}"
    ROLLOUT=()
fi

GENERATORS=()
IFS=, read -r -a SEED_LIST <<<"$SEEDS"
for reward in "${REWARDS[@]}"; do
    for seed in "${SEED_LIST[@]}"; do
        GENERATORS+=("$(stage_dir train)/${reward}_seed${seed}/generator.pt")
    done
done
if [[ -n "${HEI_GENERATORS:-}" ]]; then
    [[ "$HEI_GENERATORS" =~ ^[A-Za-z0-9_./-]+(,[A-Za-z0-9_./-]+)*$ ]] ||
        die "HEI_GENERATORS='$HEI_GENERATORS' is not allowed; need generator.pt paths separated by commas"
    IFS=, read -r -a GENERATORS <<<"$HEI_GENERATORS"
fi

multirun train train.py "experiment=$PRESET" exo=gems "reward=$(join "${REWARDS[@]}")" "seed=$SEEDS" \
    "${FINETUNE_OVERRIDES[@]}" 'hydra.sweep.subdir=${hydra.runtime.choices.reward}_seed${seed}'
multirun rollout rollout.py "generator=$(join "${GENERATORS[@]}")" "$(hei_samples)" "rollout.phase0=$PHASES" \
    "env.num_envs=$(hei_n_samples)" "groups_from_app=[mee]" mee=umberger2010 figures=false video.enabled=false \
    "${ROLLOUT[@]}"
single report report.py "sweeps=[$(stage_dir train),$(stage_dir rollout)]" "label_by=[reward]"
finish
