#!/usr/bin/env bash
# Ship a pathology fine-tune at the study's budget (docs/training.md sec. 9.2, models/training/README.md):
#   tools/pathology_ship.sh RUN_DIR ROW [ITERATION]        (ITERATION: the budget, 300)
#   tools/pathology_ship.sh outputs/experiments/pathology_finetune/train/calcaneal_seed0 calcaneal
#   tools/pathology_ship.sh outputs/experiments/pathology_finetune/train/calcaneal_nohei_seed0 calcaneal_nohei
# Runs the acceptance at ITERATION (tools/pathology_budget_probe.sh; skipped when its acceptance.log
# is there), then writes models/pathology_ROW/{generator.pt, acceptance.json, MODEL_CARD.md} and the
# training state models/training/pathology/ROW/ckpt_ITERATION.pt, and removes ROW_inprogress/ beside
# it. The card is tools/pathology_card.py's; what the acceptance means for the preset is added by hand.
set -euo pipefail
cd "$(dirname "$0")/.."

[[ $# -ge 2 && $# -le 3 ]] || { sed -n '2,9{s/^# \{0,1\}//;p;}' "$0"; exit 2; }
RUN_DIR="${1%/}" ROW="$2" ITER="${3:-300}"
[[ "$ROW" =~ ^[a-z]+(_nohei)?$ ]] || { echo "ROW='$ROW' is not allowed; need a preset name, e.g. calcaneal or calcaneal_nohei" >&2; exit 2; }
[[ "$ITER" =~ ^[0-9]+$ ]] || { echo "ITERATION='$ITER' is not allowed; need a whole number" >&2; exit 2; }
NAME="$(basename "$RUN_DIR")"
PROBE="$(dirname "$(dirname "$RUN_DIR")")/budget/${NAME}_it$ITER"
[[ -f "$PROBE/acceptance.log" ]] || tools/pathology_budget_probe.sh "$RUN_DIR" "$ITER"

MODEL=models/pathology_$ROW STATE=models/training/pathology/$ROW
mkdir -p "$MODEL" "$STATE"
cp "$PROBE/$NAME/generator.pt" "$MODEL/generator.pt"
# the acceptance's summary line, naming the shipped file (the probe ran it under the probe's path)
tail -1 "$PROBE/acceptance.log" | python -c '
import json, sys
line = json.loads(sys.stdin.read())
line["generator"] = sys.argv[1]
print(json.dumps(line))' "$MODEL/generator.pt" >"$MODEL/acceptance.json"
python tools/pathology_card.py "$RUN_DIR" --iteration "$ITER" --generator "$MODEL/generator.pt" \
    --acceptance "$PROBE/acceptance.log" >"$MODEL/MODEL_CARD.md"
CKPT="$(find "$RUN_DIR" "$PROBE" -name "ckpt_$ITER.pt" -print -quit)"
cp "$CKPT" "$STATE/ckpt_$ITER.pt"
rm -rf "models/training/pathology/${ROW}_inprogress"
echo "shipped $MODEL (card, acceptance: $(cat "$MODEL/acceptance.json")) and $STATE/ckpt_$ITER.pt"
