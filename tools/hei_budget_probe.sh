#!/usr/bin/env bash
# The fine-tune budget of the HEI ablation (docs/training.md sec. 9.1): export one checkpoint
# of a running or finished exo training and measure its delay response at 4 km/h, 8 N m, so the
# budget is where the response stops changing between checkpoints.
#   tools/hei_budget_probe.sh RUN_DIR ITERATION [PHASES]
#   tools/hei_budget_probe.sh outputs/experiments/hei_finetune/train/hei_seed0 100 0.0,0.5
# Writes RUN_DIR/../../budget/<run>_it<ITERATION>/{<run>,rollout,report}; report/hei_response_folds.csv
# holds the fold changes 0.05 -> 0.25 s and 0.15 -> 0.25 s (exoplore/analysis/hei_response.py),
# report/exo_landscape.csv the CoT change at matched speed at 8 and 16 N m without delay.
# One thread; the checkpoint is copied first, so a training that rotates it out does not matter.
set -euo pipefail
cd "$(dirname "$0")/.."
source launchers/_exo_design.sh

[[ $# -ge 2 ]] || { sed -n '2,8{s/^# \{0,1\}//;p;}' "$0"; exit 2; }
RUN_DIR="${1%/}" ITER="$2" PHASES="${3:-0.0,0.5}"
[[ "$ITER" =~ ^[0-9]+$ ]] || { echo "ITERATION='$ITER' is not allowed; need a whole number" >&2; exit 2; }
# The trainer keeps its last 3 checkpoints; copies kept elsewhere in the run dir (e.g. kept/) count too.
CKPT="$(find "$RUN_DIR" -name "ckpt_$ITER.pt" -print -quit)"
[[ -n "$CKPT" ]] || { echo "no ckpt_$ITER.pt under $RUN_DIR; have: $(find "$RUN_DIR" -name 'ckpt_*.pt' -printf '%f ')" >&2; exit 2; }
NAME="$(basename "$RUN_DIR")" # <reward>_seed<k>: the report reads the reward from it
OUT="$(dirname "$(dirname "$RUN_DIR")")/budget/${NAME}_it$ITER"
mkdir -p "$OUT/resume"
cp "$CKPT" "$OUT/resume/"

# The run's own overrides, its iterations set to the checkpoint's: train.py resumes and, with no
# iteration left, only exports the generator.
mapfile -t OVERRIDES < <(sed -n 's/^- //p' "$RUN_DIR/.hydra/overrides.yaml" | grep -vE '^(iterations|resume|init_from)=')
python train.py "${OVERRIDES[@]}" "iterations=$ITER" "resume=$PWD/$OUT/resume" logger=none \
    env.physics_threads=1 update_threads=1 torch_threads=1 "hydra.run.dir=$OUT/$NAME"

# 4 km/h: the kappa = 0 rows at 0.8x, 1x, 1.2x the stride (the matched-speed baseline), the delay
# response at 8 N m, and 8 and 16 N m without delay (does the walker use the device?)
read -r stride cadence <<<"${HEI_RATIOS[2]}"
samples="samples=[$(baseline_samples "$stride" "$cadence")"
for d in 0.05 0.15 0.25; do
    samples+=" {stride_ratio: $stride, cadence_ratio: $cadence, kappa: $HEI_KAPPA, delay: $d},"
done
samples+=" {stride_ratio: $stride, cadence_ratio: $cadence, kappa: $HEI_KAPPA, delay: 0},"
samples+=" {stride_ratio: $stride, cadence_ratio: $cadence, kappa: 16, delay: 0}]"
python rollout.py -m "generator=$OUT/$NAME/generator.pt" "$samples" "rollout.phase0=$PHASES" \
    env.num_envs=8 env.physics_threads=1 figures=false video.enabled=false \
    "hydra.sweep.dir=$OUT/rollout" 'hydra.sweep.subdir=phase${rollout.phase0}'
python report.py "sweeps=[$OUT/rollout]" "hydra.run.dir=$OUT/report"
column -s, -t <"$OUT/report/hei_response_folds.csv" | cut -c1-200
