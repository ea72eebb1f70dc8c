#!/usr/bin/env bash
# The published results (docs/results.md) from the shipped generators, every figure by one command:
#   launchers/results.sh [--quick] [--stages pws,validate,...] [--dry-run]
#   RESULTS_SAMPLES=20000 launchers/results.sh --stages sample,optimize,publish
#     (a bigger dataset; the default is 5,000 LHS samples in the paper's box, delay 0-0.5 s, with the
#     paper's cycle filter: skip 3 s and 5 cycles, keep 10 -- ~2.6 h on one core, resumable;
#     RESULTS_SAMPLE_CYCLES=2,5 RESULTS_DELAY_MAX=0.2 gives the shorter form of 2026-12-21)
#   RESULTS_CYCLES=5,10 RESULTS_HEI_PHASES=0.0,0.2,0.4,0.6,0.8 launchers/results.sh --stages hei_response,...
#     (the HEI response with the paper's cycle filter from 5 start phases; default: 2,5 and 2 phases)
# Stages (single local runs but exo_grid; outputs under outputs/experiments/results/<stage>):
#   pws        evalPWS of models/healthy_noexo on a 5x5 stride x cadence grid (0.64-2.06 m/s
#              commanded), CoT by Umberger 2010 (J/kg/m, comparable with the human U-curve)
#   pws_paper  the same grid with the generator's own MEE (the paper's alpha-beta model, own units)
#   pws_fit    the same grid in joules, PWS = the minimum of a quadratic fitted to the lower
#              envelope over the *measured* speeds (the paper's Alg. 2 takes the grid argmin)
#   validate   rollout at 1.25 m/s: kinematics vs the human reference (NRMSE / R / NDTW), GRF, GIF
#   exo_check  models/healthy_gems at several (kappa, delay): does it still walk?
#   exo_grid   models/healthy_gems at 1.22 m/s on kappa {4,8,12,16,21} N m x delay {0,0.1,...,0.5} s
#              plus kappa = 0 rows at stride 1.0, 0.8 and 1.2 (33 samples; the two others give the
#              matched-speed baseline: launchers/_exo_design.sh), a multirun of one job per start
#              phase (rollout.phase0 = 0.0,0.2,...,0.8; --quick: kappa {0,8} x delay {0.1,0.3}, 2 phases)
#   exo_grid_report  report.py on exo_grid: exo_landscape.png|csv|md, the CoT change vs kappa = 0
#              averaged over the phases (+- SE; single cells move ~0.5 % from trajectory chaos),
#              with metabolic power, speed and the CoT change at matched speed
#   exo_gaits  the same at four other gaits (0.73-1.51 m/s): kappa {8,16} N m x delay {0,0.05,0.1} s
#              plus kappa = 0 rows per gait (--quick: two gaits, kappa 8, delay 0)
#   exo_gaits_report  report.py on exo_gaits: exo_gaits_landscape.png|csv|md
#   hei_response  the three exo generators (models/healthy_gems: r_HEI; models/ablation_assist,
#              models/ablation_none: the HEI ablation) at kappa 8 N m x delay {0.05,...,0.25} s at 2, 3, 4, 5 km/h
#              along the human step length / cadence relation, plus kappa = 0 rows per speed (32
#              samples, CoT and metabolic power in joules: umberger2010), one job per start phase
#              (RESULTS_HEI_PHASES, default 0.0,0.5; --quick: 2 speeds x 2 delays, 1 phase), the
#              cycle filter of RESULTS_CYCLES as the sample stage (5,10: the paper's)
#   hei_response_report  report.py on hei_response: hei_response.png|csv, hei_response_folds.csv|md
#              (fold changes 0.05 -> 0.25 s and 0.15 -> 0.25 s), hei_response_paper.csv|md (beside
#              the paper's numbers), hei_response.md
#   sample     LHS CoT dataset of models/healthy_gems over (stride, cadence, kappa, delay) in the
#              paper's box (delay 0-0.5 s: RESULTS_DELAY_MAX), RESULTS_SAMPLES (5,000) rollouts with
#              the cycle filter of RESULTS_SAMPLE_CYCLES (5,10: the paper's)
#   optimize   surrogate fit and the optimal (kappa, delay) at 16 speeds, the surrogate checked
#              against the exo_grid and exo_gaits landscapes (surrogate_vs_direct.png)
#   optimize_free  the same without the gain penalty (lambda_1 = 0): is any assistance predicted to help?
#   optimize_log   the same as optimize with the surrogate fitted to log CoT (surrogate.target=log_cot)
#   surrogate_ablation  launchers/surrogate_ablation.sh in its workstation form on this page's exo
#              generator, sample dataset and landscapes (LHS vs grid at 1,296, dataset size 1k-5k,
#              Huber vs MSE, gradient penalty 0.1 vs 0.01; its own stages and outputs under
#              outputs/experiments/surrogate_ablation, the grid sampled there: 39 min on one thread)
#   publish    copy the figures and tables into docs/figures/results/ (with the ablation's
#              surrogate_table.md|csv)

source "$(dirname "${BASH_SOURCE[0]}")/_common.sh"
source "$(dirname "${BASH_SOURCE[0]}")/_exo_design.sh"
EXPERIMENT=results
parse_args "$@"

HEALTHY=models/healthy_noexo/generator.pt
GEMS=models/healthy_gems/generator.pt
# the HEI ablation: one exo generator per HEI reward (hei, assist, none), the same fine-tune each
HEI_ABLATION="$GEMS,models/ablation_assist/generator.pt,models/ablation_none/generator.pt"
GRID=('grid.stride_ratio=[0.7,0.85,1.0,1.15,1.3]' 'grid.cadence_ratio=[0.75,0.9,1.0,1.15,1.3]')
JOULES=('groups_from_app=[mee]' mee=umberger2010)
N_SAMPLES="${RESULTS_SAMPLES:-5000}"
DELAY_MAX="${RESULTS_DELAY_MAX:-0.5}"
[[ "$DELAY_MAX" =~ ^[0-9]*\.?[0-9]+$ ]] || die "RESULTS_DELAY_MAX='$DELAY_MAX' is not allowed; need seconds like 0.2"
SAMPLE_CYCLES="${RESULTS_SAMPLE_CYCLES:-5,10}" CYCLES="${RESULTS_CYCLES:-2,5}"
for v in RESULTS_SAMPLE_CYCLES=$SAMPLE_CYCLES RESULTS_CYCLES=$CYCLES; do
    [[ "${v#*=}" =~ ^[0-9]+,[1-9][0-9]*$ ]] || die "${v%%=*}='${v#*=}' is not allowed; need SKIP,KEEP like 5,10"
done
# window SKIP,KEEP: the rollout.* cycle filter (the paper's 5,10 also drops the first 3 s)
window() {
    local skip_time=2.0
    [[ "$1" == 5,10 ]] && skip_time=3.0
    echo "rollout.skip_time=$skip_time rollout.skip_cycles=${1%,*} rollout.n_cycles=${1#*,} rollout.extra_cycles=1"
}
read -r -a SAMPLE <<<"$(window "$SAMPLE_CYCLES")"
read -r -a HEI_WINDOW <<<"$(window "$CYCLES")"
[[ "$CYCLES" == 5,10 ]] && HEI_WINDOW=()  # rollout.py's own window: the paper's (RolloutOptionsConfig, exoplore/apps/generator.py)
BOX=("bounds.delay=[0,$DELAY_MAX]")
FIT=()
EXO_KAPPAS=(4 8 12 16 21)  # N m, each with every delay, plus one kappa = 0 row (the baseline)
EXO_DELAYS=(0 0.1 0.2 0.3 0.4 0.5)  # s
EXO_PHASES=0.0,0.2,0.4,0.6,0.8
GAITS=("0.7 0.9" "0.85 1.0" "1.15 1.1" "1.2 0.75")  # (stride, cadence) ratios away from the reference
GAIT_KAPPAS=(8 16) GAIT_DELAYS=(0 0.05 0.1)
HEI_PHASES="${RESULTS_HEI_PHASES:-0.0,0.5}"
[[ "$HEI_PHASES" =~ ^[0-9.]+(,[0-9.]+)*$ ]] ||
    die "RESULTS_HEI_PHASES='$HEI_PHASES' is not allowed; need start phases like 0.0,0.5"
if ((QUICK)); then
    GRID=('grid.stride_ratio=[0.85,1.15]' 'grid.cadence_ratio=[0.9,1.1]')
    N_SAMPLES=64
    SAMPLE=(rollout.skip_time=1.0 rollout.skip_cycles=1 rollout.n_cycles=3 rollout.extra_cycles=1)
    FIT=(surrogate.epochs=300 surrogate.patience=100 optimizer.n_starts=2)
    EXO_KAPPAS=(8) EXO_DELAYS=(0.1 0.3) EXO_PHASES=0.0,0.5
    GAITS=("0.7 0.9" "1.15 1.1") GAIT_KAPPAS=(8) GAIT_DELAYS=(0)
    HEI_RATIOS=("${HEI_RATIOS[0]}" "${HEI_RATIOS[2]}") HEI_DELAYS=(0.05 0.25) HEI_PHASES=0.0
    HEI_WINDOW=("${SAMPLE[@]}")
fi
GIF=(video.enabled=true video.format=gif video.max_seconds=5 video.fps=12 video.width=320
     video.height=240 video.distance=3.0)
EXO_SAMPLES='samples=[{stride_ratio: 1.0, cadence_ratio: 1.0, kappa: 0, delay: 0}, {stride_ratio: 1.0, cadence_ratio: 1.0, kappa: 5, delay: 0.1}, {stride_ratio: 1.0, cadence_ratio: 1.0, kappa: 10, delay: 0.2}, {stride_ratio: 1.0, cadence_ratio: 1.0, kappa: 15, delay: 0.3}, {stride_ratio: 1.0, cadence_ratio: 1.0, kappa: 21, delay: 0.5}, {stride_ratio: 0.8, cadence_ratio: 0.9, kappa: 10, delay: 0.1}, {stride_ratio: 1.2, cadence_ratio: 1.1, kappa: 10, delay: 0.3}]'

EXO_GRID="samples=[$(baseline_samples 1.0 1.0)"
for k in "${EXO_KAPPAS[@]}"; do
    for d in "${EXO_DELAYS[@]}"; do
        EXO_GRID+=" {stride_ratio: 1.0, cadence_ratio: 1.0, kappa: $k, delay: $d},"
    done
done
EXO_GRID="${EXO_GRID%,}]"
EXO_N=$((1 + ${#BASELINE_SCALES[@]} + ${#EXO_KAPPAS[@]} * ${#EXO_DELAYS[@]}))  # one sim per sample
EXO_GAITS="samples=["
for g in "${GAITS[@]}"; do
    read -r stride cadence <<<"$g"
    [[ "$EXO_GAITS" == "samples=[" ]] || EXO_GAITS+=" "
    EXO_GAITS+="$(baseline_samples "$stride" "$cadence")"
    for k in "${GAIT_KAPPAS[@]}"; do
        for d in "${GAIT_DELAYS[@]}"; do
            EXO_GAITS+=" {stride_ratio: $stride, cadence_ratio: $cadence, kappa: $k, delay: $d},"
        done
    done
done
EXO_GAITS="${EXO_GAITS%,}]"
EXO_GAITS_N=$((${#GAITS[@]} * (1 + ${#BASELINE_SCALES[@]} + ${#GAIT_KAPPAS[@]} * ${#GAIT_DELAYS[@]})))
# the direct landscapes the surrogate is checked against: those the exo stages have written by
# the time optimize runs (all of them in a dry run)
landscapes() {
    local files=() f
    for f in "$(stage_dir exo_grid_report)/exo_landscape.csv" "$(stage_dir exo_gaits_report)/exo_landscape.csv"; do
        if ((DRY_RUN)) || [[ -f "$f" ]]; then files+=("$f"); fi
    done
    echo "check_landscape=[$(join "${files[@]}")]"
}

single pws pws.py "generator=$HEALTHY" "${GRID[@]}" "${JOULES[@]}" env.num_envs=25
single pws_paper pws.py "generator=$HEALTHY" "${GRID[@]}" env.num_envs=25
single pws_fit pws.py "generator=$HEALTHY" "${GRID[@]}" "${JOULES[@]}" env.num_envs=25 method=quadratic \
    speed_from=measured
# 1.25 m/s = 1.0 x 0.67 m x 1.03 x 1.82 steps/s (the human PWS)
single validate rollout.py "generator=$HEALTHY" stride_ratio=1.0 cadence_ratio=1.03 "${JOULES[@]}" "${GIF[@]}"
single exo_check rollout.py "generator=$GEMS" "$EXO_SAMPLES" env.num_envs=7 figures=false video.enabled=false
multirun exo_grid rollout.py "generator=$GEMS" "$EXO_GRID" "rollout.phase0=$EXO_PHASES" "env.num_envs=$EXO_N" \
    figures=false video.enabled=false
single exo_grid_report report.py "sweeps=$(stage_dir exo_grid)"
multirun exo_gaits rollout.py "generator=$GEMS" "$EXO_GAITS" "rollout.phase0=$EXO_PHASES" "env.num_envs=$EXO_GAITS_N" \
    figures=false video.enabled=false
single exo_gaits_report report.py "sweeps=$(stage_dir exo_gaits)"
multirun hei_response rollout.py "generator=$HEI_ABLATION" "$(hei_samples)" "rollout.phase0=$HEI_PHASES" \
    "env.num_envs=$(hei_n_samples)" "${JOULES[@]}" "${HEI_WINDOW[@]}" figures=false video.enabled=false
single hei_response_report report.py "sweeps=$(stage_dir hei_response)"
single sample sample.py "generator=$GEMS" method=lhs "n_samples=$N_SAMPLES" seed=42 \
    "dataset_dir=$(stage_dir sample)/dataset" "${BOX[@]}" "${SAMPLE[@]}"
single optimize optimize.py "dataset.path=$(stage_dir sample)/dataset" "$(landscapes)" "${FIT[@]}"
single optimize_free optimize.py "dataset.path=$(stage_dir sample)/dataset" lambda_1=0 'figure.lambda_grads=[]' \
    "$(landscapes)" "${FIT[@]}"
single optimize_log optimize.py "dataset.path=$(stage_dir sample)/dataset" surrogate.target=log_cot "$(landscapes)" \
    "${FIT[@]}"

if want_stage surrogate_ablation; then
    ablation=(launchers/surrogate_ablation.sh --jobs "$N_JOBS" --out "$OUT_ROOT")
    ((QUICK)) && ablation+=(--quick)
    ((DRY_RUN)) && ablation+=(--dry-run)
    checks="$(landscapes)" && checks="${checks#check_landscape=[}"  # the files, comma-separated
    EXOPLORE_GENERATOR="$GEMS" EXOPLORE_LHS_DATASET="$(stage_dir sample)/dataset" \
        EXOPLORE_CHECK_LANDSCAPE="${checks%]}" "${ablation[@]}" || die "stage surrogate_ablation failed"
fi

if want_stage publish; then
    DEST=docs/figures/results
    if ((DRY_RUN)); then
        echo "copy the figures and tables of $(stage_dir '*') into $DEST/"
    else
        mkdir -p "$DEST"
        copy() {  # copy STAGE FILE NEW_NAME: a missing file (stage not run) is reported, not fatal
            local src
            src="$(stage_dir "$1")/$2"
            if [[ -f "$src" ]]; then cp "$src" "$DEST/$3"; else echo "publish: no $src (stage $1 not run)" >&2; fi
        }
        for f in pws_curve.png pws_curve.csv speed_measures.png speed_measures.csv pws_points.csv pws.json; do
            copy pws "$f" "healthy_${f}"
            copy pws_paper "$f" "healthy_paper_mee_${f}"
        done
        for f in pws_curve.png pws_curve.csv pws.json; do copy pws_fit "$f" "healthy_fit_${f}"; done
        for f in kinematics_0.png kinematics_0.csv validation_0.csv grf_0.png grf_0.csv measures.csv; do
            copy validate "$f" "validate_${f}"
        done
        copy validate video_0.gif walker.gif
        copy exo_check measures.csv exo_check_measures.csv
        for f in exo_landscape.png exo_landscape.csv exo_landscape.md; do
            copy exo_grid_report "$f" "$f"
            copy exo_gaits_report "$f" "exo_gaits_${f#exo_}"
        done
        for f in hei_response.png hei_response.csv hei_response.md hei_response_folds.csv hei_response_folds.md \
            hei_response_paper.csv hei_response_paper.md; do
            copy hei_response_report "$f" "$f"
        done
        for f in optimum.csv summary.json landscape.csv optimum_vs_speed.csv raw_exo_effect.csv surrogate_vs_direct.csv; do
            copy optimize "$f" "optimize_${f}"
            copy optimize_free "$f" "optimize_free_${f}"
            copy optimize_log "$f" "optimize_log_${f}"
        done
        for stage in optimize optimize_free optimize_log; do
            for f in "$(stage_dir "$stage")"/*.png; do [[ -f "$f" ]] && cp "$f" "$DEST/${stage}_$(basename "$f")"; done
        done
        copy sample dataset/sample_summary.json sample_summary.json
        for f in surrogate_table.md surrogate_table.csv; do
            src="$OUT_ROOT/surrogate_ablation/report/$f"
            if [[ -f "$src" ]]; then cp "$src" "$DEST/surrogate_ablation_$f"; else echo "publish: no $src" >&2; fi
        done
    fi
fi
finish
