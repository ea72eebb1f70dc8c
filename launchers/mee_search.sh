#!/usr/bin/env bash
# MEE (alpha, beta) search (paper Alg. 1 + Alg. 2, App. "Determining Metabolic Energy Expenditure
# Parameters"): train one generator without the exo per (alpha, beta, seed), evalPWS of each
# (pws.json written into its job dir), pick the pair whose PWS is closest to 1.25 m/s, report.
# The paper shows the PWS-vs-alpha figure but lists no candidates; ours bracket the chosen
# (1.5, 1.0): alpha in {1.0, 1.25, 1.5, 1.75, 2.0} x beta in {1.0, 2.0, 3.0} x 2 seeds = 30 jobs.
#   launchers/mee_search.sh [--quick] [--cluster slurm] [--wandb] [--dry-run]
# Workstation form (a departure: fine-tunes instead of trainings from scratch): every candidate
# starts from one walker's checkpoint (init_from; its schedules continue that clock) and trains
# the same number of iterations; beta stays 1.0 (the paper: beta has little effect on the PWS);
# evalPWS on the 5 x 5 grid of benchmarks/human_alignment.py. The walker's own simulation
# settings go in --set, since a fine-tune composes its config from the command line:
#   launchers/mee_search.sh --finetune CKPT --iterations 100 [--alphas 1.0,1.5,2.0]
#       [--set 'experiment=workstation assist=none env.pd_damping=tracking']
# Stages: train -> pws (evalPWS per job + selection) -> report.

source "$(dirname "${BASH_SOURCE[0]}")/_common.sh"
EXPERIMENT=mee_search
FINETUNE_OK=1 ALPHAS_ARG=""
REST=()
while (($#)); do
    case "$1" in
        --alphas) ALPHAS_ARG="${2:?--alphas needs a list like 1.0,1.5,2.0}"; shift 2 ;;
        *) REST+=("$1"); shift ;;
    esac
done
parse_args "${REST[@]}"
[[ -z "$ALPHAS_ARG" || "$ALPHAS_ARG" =~ ^[0-9.]+(,[0-9.]+)*$ ]] || die "--alphas '$ALPHAS_ARG' is not allowed; need e.g. 1.0,1.5,2.0"
EXTRA=("${FINETUNE_OVERRIDES[@]}")

if [[ -n "$FINETUNE" ]]; then
    EXPERIMENT=mee_finetune
    PRESET=workstation ALPHAS="${ALPHAS_ARG:-1.0,1.5,2.0}" BETAS=1.0 SEEDS="${SEEDS:-0}"
    PWS_GRID=("grid.stride_ratio=[0.7,0.85,1.0,1.15,1.3]" "grid.cadence_ratio=[0.75,0.9,1.0,1.15,1.3]")
elif ((QUICK)); then
    PRESET=quick ALPHAS="${ALPHAS_ARG:-1.0,1.5,2.0}" BETAS=1.0 SEEDS="${SEEDS:-0}"
    PWS_GRID=("grid.stride_ratio=[0.8,1.0,1.2]" "grid.cadence_ratio=[0.9,1.0,1.1]" rollout.skip_cycles=2 rollout.n_cycles=3)
else
    PRESET=paper_noexo ALPHAS="${ALPHAS_ARG:-1.0,1.25,1.5,1.75,2.0}" BETAS=1.0,2.0,3.0 SEEDS="${SEEDS:-0,1}"
    PWS_GRID=()
fi

multirun train train.py "experiment=$PRESET" exo=none mee=alpha_beta "mee.alpha=$ALPHAS" "mee.beta=$BETAS" \
    "seed=$SEEDS" "${EXTRA[@]}" 'hydra.sweep.subdir=alpha${mee.alpha}_beta${mee.beta}_seed${seed}'
# One pws.py job: evalPWS of every trained generator without a pws.json (into its job dir), then Alg. 1.
multirun_one pws pws.py "select=$(stage_dir train)" "${PWS_GRID[@]}"
single report report.py "sweeps=[$(stage_dir train)]" "label_by=[mee.alpha,mee.beta]"
finish
