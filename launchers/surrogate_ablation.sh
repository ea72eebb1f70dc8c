#!/usr/bin/env bash
# Surrogate ablations (paper App. "Huber loss and Latin Hypercube sampling ...", "Dataset Size
# Required ...", Fig. 8 gradient penalty): from one generator with the exo, sample CoT datasets by
# LHS (5k, 10k, 20k, 60k samples) and by a uniform grid (16^4 = 65,536, the k^4 nearest 60k), then
# fit + optimise on: LHS vs grid (60k, Huber), dataset size (LHS, Huber), Huber vs MSE (LHS 60k),
# lambda_grad 0.1 vs 0.01 (LHS 60k, Huber); the report gathers the optimum tables and figures.
#   launchers/surrogate_ablation.sh [--quick] [--cluster slurm] [--dry-run]
#   EXOPLORE_GENERATOR=outputs/.../generator.pt launchers/surrogate_ablation.sh   # reuse a generator
# Workstation form (a departure: one LHS dataset instead of four): reuse an LHS dataset of the
# generator, e.g. results.sh's paper-scale one, and check every surrogate against direct rollouts:
#   EXOPLORE_GENERATOR=models/healthy_gems/generator.pt \
#   EXOPLORE_LHS_DATASET=outputs/experiments/results/sample/dataset \
#   EXOPLORE_CHECK_LANDSCAPE=outputs/experiments/results/exo_grid_report/exo_landscape.csv \
#     launchers/surrogate_ablation.sh
# skips train and sample_lhs; the sizes (EXOPLORE_LHS_SIZES, default 1000,2000,5000) are the
# dataset's first N design samples (optimize.py dataset.first: random subsets of the one Latin
# hypercube, not Latin themselves); the grid stage samples EXOPLORE_GRID_N (default 6^4 = 1296)
# rollouts with the paper's window (skip 3 s and 5 cycles, keep 10: the dataset's own must match),
# compared with the LHS dataset's first 1296.
# Stages: train -> sample_lhs, sample_grid -> optimize_sampling, optimize_size, optimize_loss,
# optimize_lambda_grad -> report.

source "$(dirname "${BASH_SOURCE[0]}")/_common.sh"
EXPERIMENT=surrogate_ablation
parse_args "$@"

if ((QUICK)); then
    PRESET=quick SEEDS="${SEEDS:-0}"
    LHS_SIZES=(256 512) BIG=512 GRID_N=256  # 4^4
    SAMPLE=(rollout.skip_cycles=2 rollout.n_cycles=3)
    FIT=(surrogate.epochs=300 surrogate.patience=100 optimizer.n_starts=2 speeds.num=4)
else
    PRESET=paper_exo SEEDS="${SEEDS:-0}"
    LHS_SIZES=(5000 10000 20000 60000) BIG=60000 GRID_N=65536  # 16^4
    SAMPLE=()
    FIT=()
fi
SEED="${SEEDS%%,*}"  # one generator
GENERATOR="${EXOPLORE_GENERATOR:-$(stage_dir train)/seed${SEED}/generator.pt}"
LHS_DIR() { echo "$(stage_dir sample_lhs)/lhs_n$1/dataset"; }
CHECK=()
if [[ -n "${EXOPLORE_CHECK_LANDSCAPE:-}" ]]; then
    CHECK=("check_landscape=[$EXOPLORE_CHECK_LANDSCAPE]")
fi
if [[ -n "${EXOPLORE_LHS_DATASET:-}" ]]; then  # the workstation form
    [[ -n "${EXOPLORE_GENERATOR:-}" ]] || die "EXOPLORE_LHS_DATASET needs EXOPLORE_GENERATOR (the generator it was sampled from)"
    ((DRY_RUN)) || [[ -f "$EXOPLORE_LHS_DATASET/manifest.json" ]] ||
        die "EXOPLORE_LHS_DATASET='$EXOPLORE_LHS_DATASET' is not allowed; need a dataset dir of sample.py (manifest.json)"
    IFS=, read -r -a LHS_SIZES <<<"${EXOPLORE_LHS_SIZES:-1000,2000,5000}"
    GRID_N="${EXOPLORE_GRID_N:-1296}"
    SAMPLE=(rollout.skip_time=3.0 rollout.skip_cycles=5 rollout.n_cycles=10 rollout.extra_cycles=1)
fi
GRID_DIR="$(stage_dir sample_grid)/grid_n${GRID_N}/dataset"
NO_EXTRA_FITS="figure.lambda_grads=[]"  # the Fig. 8 extra surrogates only in the lambda_grad stage

if [[ -n "${EXOPLORE_LHS_DATASET:-}" ]]; then
    BIG_SET="$EXOPLORE_LHS_DATASET"
    SIZE_SETS=("dataset.path=$BIG_SET" "dataset.first=$(join "${LHS_SIZES[@]}")" 'hydra.sweep.subdir=first${dataset.first}')
    SAMPLING_SETS=("dataset.path=$BIG_SET,$GRID_DIR" "dataset.first=$GRID_N")  # a grid's first GRID_N: all of it
else
    SIZES=()
    for n in "${LHS_SIZES[@]}"; do SIZES+=("$(LHS_DIR "$n")"); done
    BIG_SET="$(LHS_DIR "$BIG")"
    SIZE_SETS=("dataset.path=$(join "${SIZES[@]}")")
    SAMPLING_SETS=("dataset.path=$BIG_SET,$GRID_DIR")
    if [[ -z "${EXOPLORE_GENERATOR:-}" ]]; then
        multirun_one train train.py "experiment=$PRESET" exo=gems "seed=$SEED" 'hydra.sweep.subdir=seed${seed}'
    fi
    multirun sample_lhs sample.py "generator=$GENERATOR" method=lhs "n_samples=$(join "${LHS_SIZES[@]}")" seed=42 \
        'hydra.sweep.subdir=lhs_n${n_samples}' "${SAMPLE[@]}"
fi
multirun_one sample_grid sample.py "generator=$GENERATOR" method=grid "n_samples=$GRID_N" seed=42 \
    'hydra.sweep.subdir=grid_n${n_samples}' "${SAMPLE[@]}"
multirun optimize_sampling optimize.py "${SAMPLING_SETS[@]}" surrogate_loss=huber \
    "$NO_EXTRA_FITS" "${CHECK[@]}" "${FIT[@]}"
multirun optimize_size optimize.py "${SIZE_SETS[@]}" surrogate_loss=huber "$NO_EXTRA_FITS" "${CHECK[@]}" "${FIT[@]}"
multirun optimize_loss optimize.py "dataset.path=$BIG_SET" surrogate_loss=huber,mse "$NO_EXTRA_FITS" \
    'hydra.sweep.subdir=${hydra.runtime.choices.surrogate_loss}' "${CHECK[@]}" "${FIT[@]}"
multirun optimize_lambda_grad optimize.py "dataset.path=$BIG_SET" surrogate_loss=huber \
    surrogate.lambda_grad=0.1,0.01 'hydra.sweep.subdir=lambda_grad${surrogate.lambda_grad}' "${CHECK[@]}" "${FIT[@]}"
single report report.py "sweeps=[$(join "$(stage_dir optimize_sampling)" "$(stage_dir optimize_size)" \
    "$(stage_dir optimize_loss)" "$(stage_dir optimize_lambda_grad)")]"
finish
