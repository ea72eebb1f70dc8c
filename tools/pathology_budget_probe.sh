#!/usr/bin/env bash
# The fine-tune budget of the pathology study (docs/training.md sec. 9.2): export checkpoints of a
# running or finished pathological training and run the study's acceptance on each (the reference
# gait from five start phases at the low end, middle and high end of the severity range, exo on at
# kappa = 0, deterministic: benchmarks/walker_acceptance.py), so the budget is where every
# severity walks and keeps walking.
#   tools/pathology_budget_probe.sh RUN_DIR ITERATION [ITERATION ...]
#   tools/pathology_budget_probe.sh outputs/experiments/pathology_finetune/train/crouch_seed0 300 350
# Writes RUN_DIR/../../budget/<run>_it<ITERATION>/{<run>/generator.pt,acceptance.log} and appends
# one JSON line per checkpoint ({"iteration", "walking_per_severity", "up_mean_s", "accepted"}) to
# RUN_DIR/../../budget/<run>_acceptance.jsonl. One thread; each checkpoint is copied first, so a
# training that rotates it out does not matter.
set -euo pipefail
cd "$(dirname "$0")/.."

[[ $# -ge 2 ]] || { sed -n '2,12{s/^# \{0,1\}//;p;}' "$0"; exit 2; }
RUN_DIR="${1%/}"
shift
NAME="$(basename "$RUN_DIR")"
BUDGET="$(dirname "$(dirname "$RUN_DIR")")/budget"
# The run's own overrides, its iterations set to the checkpoint's: train.py resumes and, with no
# iteration left, only exports the generator.
mapfile -t OVERRIDES < <(sed -n 's/^- //p' "$RUN_DIR/.hydra/overrides.yaml" |
    grep -vE '^(iterations|resume|init_from|hydra\.|env\.physics_threads|update_threads|torch_threads)')
for ITER in "$@"; do
    [[ "$ITER" =~ ^[0-9]+$ ]] || { echo "ITERATION='$ITER' is not allowed; need a whole number" >&2; exit 2; }
    # The trainer keeps its last 3 checkpoints; copies kept elsewhere in the run dir (kept/) count too.
    CKPT="$(find "$RUN_DIR" -name "ckpt_$ITER.pt" -print -quit)"
    [[ -n "$CKPT" ]] || { echo "no ckpt_$ITER.pt under $RUN_DIR; have: $(find "$RUN_DIR" -name 'ckpt_*.pt' -printf '%f ')" >&2; exit 2; }
    OUT="$BUDGET/${NAME}_it$ITER"
    mkdir -p "$OUT/resume"
    cp "$CKPT" "$OUT/resume/"
    OMP_NUM_THREADS=1 python train.py "${OVERRIDES[@]}" "iterations=$ITER" "resume=$PWD/$OUT/resume" logger=none \
        env.physics_threads=1 update_threads=1 torch_threads=1 "hydra.run.dir=$OUT/$NAME" >"$OUT/export.log" 2>&1
    OMP_NUM_THREADS=1 python benchmarks/walker_acceptance.py --generator "$OUT/$NAME/generator.pt" |
        tee "$OUT/acceptance.log" | tail -1 >>"$BUDGET/${NAME}_acceptance.jsonl"
    tail -1 "$BUDGET/${NAME}_acceptance.jsonl"
done
