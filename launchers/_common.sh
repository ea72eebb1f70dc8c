# shellcheck shell=bash
# Shared part of launchers/*.sh (sourced, not run). Each script is a list of Hydra commands, one
# per stage; this file parses the common flags and turns a stage into its exact command line:
#
#   --cluster local|slurm|ray   launcher (default: $EXOPLORE_LAUNCHER or local = joblib)
#   --jobs N                    local: jobs at once (default: $EXOPLORE_N_JOBS or 2); with N > 1
#                               every job gets torch_threads=1 env.physics_threads=1 (and
#                               update_threads=1 for train.py): N jobs x 1 thread <= cores
#   --cpus N                    slurm/ray: cores per job (default 8) = env.physics_threads
#                               (= update_threads for train.py)
#   --ray-address ADDR          ray: the cluster to join (auto, or host:port of `ray start --head`;
#                               default: $EXOPLORE_RAY_ADDRESS, else a local Ray on this machine)
#   --quick                     small local variant (experiment=quick, fewer points and seeds)
#   --seeds 0,1,2               override the script's seeds
#   --wandb                     logger=wandb (offline) with group=<experiment> job_type=<stage>;
#                               default logger=csv
#   --out DIR                   root of the fixed stage dirs (default: $EXOPLORE_OUT or
#                               outputs/experiments): DIR/<experiment>/<stage>
#   --stages a,b                run only these stages (default: all, in order)
#   --dry-run                   print the exact commands, one per line, and run nothing
#   --finetune CKPT --iterations N [--set 'k=v ...']
#                               (mee_search, hei_ablation) the workstation form of the training
#                               stage: every job starts from one checkpoint (init_from; its
#                               schedules continue that clock) and trains N iterations; --set
#                               carries the source's own simulation settings, since a fine-tune
#                               composes its config from the command line
#   -h, --help
#
# A stage whose sweep has a failed job is reported and the script goes on with the next stage
# (it works on the jobs that finished); the script exits 1 at the end if any stage failed.

set -euo pipefail

DRY_RUN=0
QUICK=0
WANDB=0
LAUNCHER="${EXOPLORE_LAUNCHER:-local}"
N_JOBS="${EXOPLORE_N_JOBS:-2}"
CPUS=8
RAY_ADDRESS_ARG="${EXOPLORE_RAY_ADDRESS:-}"
SEEDS=""
OUT_ROOT="${EXOPLORE_OUT:-outputs/experiments}"
STAGES=""
FAILED_STAGES=()
ONE_JOB=0
PYTHON="${PYTHON:-python}"
FINETUNE_OK=0 # a script whose training stage has the fine-tune form sets 1 before parse_args
FINETUNE="" ITERATIONS="" SET_ARG=""
FINETUNE_OVERRIDES=()

usage() {
    # The script's own header comment, then the common flags above.
    sed -n '2,/^$/{s/^# \{0,1\}//;p;}' "$0"
    sed -n '3,/^$/{s/^# \{0,1\}//;p;}' "${BASH_SOURCE[0]}"
}

die() {
    echo "$(basename "$0"): $*" >&2
    exit 2
}

parse_args() {
    while (($#)); do
        case "$1" in
            --cluster) LAUNCHER="${2:?--cluster needs local, slurm or ray}"; shift 2 ;;
            --cluster=*) LAUNCHER="${1#*=}"; shift ;;
            --jobs) N_JOBS="${2:?--jobs needs a number}"; shift 2 ;;
            --cpus) CPUS="${2:?--cpus needs a number}"; shift 2 ;;
            --ray-address) RAY_ADDRESS_ARG="${2:?--ray-address needs auto or host:port}"; shift 2 ;;
            --seeds) SEEDS="${2:?--seeds needs a list like 0,1}"; shift 2 ;;
            --out) OUT_ROOT="${2:?--out needs a directory}"; shift 2 ;;
            --stages) STAGES="${2:?--stages needs a list like train,report}"; shift 2 ;;
            --quick) QUICK=1; shift ;;
            --wandb) WANDB=1; shift ;;
            --dry-run) DRY_RUN=1; shift ;;
            --finetune) FINETUNE="${2:?--finetune needs a checkpoint (file, folder or run dir)}"; shift 2 ;;
            --iterations) ITERATIONS="${2:?--iterations needs a number}"; shift 2 ;;
            --set) SET_ARG="${2?--set needs the overrides in one argument}"; shift 2 ;;
            -h | --help) usage; exit 0 ;;
            *) die "unknown option '$1' (see --help)" ;;
        esac
    done
    case "$LAUNCHER" in
        local | slurm | ray) ;;
        *) die "--cluster '$LAUNCHER' is not allowed; allowed: local, slurm, ray" ;;
    esac
    [[ "$N_JOBS" =~ ^[1-9][0-9]*$ ]] || die "--jobs '$N_JOBS' is not allowed; need an integer >= 1"
    [[ "$CPUS" =~ ^[1-9][0-9]*$ ]] || die "--cpus '$CPUS' is not allowed; need an integer >= 1"
    [[ -z "$SEEDS" || "$SEEDS" =~ ^[0-9]+(,[0-9]+)*$ ]] || die "--seeds '$SEEDS' is not allowed; need e.g. 0,1,2"
    if [[ -n "$FINETUNE$ITERATIONS$SET_ARG" ]]; then
        ((FINETUNE_OK)) || die "--finetune/--iterations/--set are not options of $(basename "$0")"
        [[ -n "$FINETUNE" ]] || die "--iterations and --set go with --finetune CKPT"
        [[ "$ITERATIONS" =~ ^[1-9][0-9]*$ ]] || die "--finetune needs --iterations N (an integer >= 1)"
        [[ -e "$FINETUNE" ]] || die "--finetune '$FINETUNE' does not exist; need a checkpoint file, folder or run dir"
        local set_overrides
        read -r -a set_overrides <<<"$SET_ARG"
        FINETUNE_OVERRIDES=("init_from=$(realpath "$FINETUNE")" "iterations=$ITERATIONS" "${set_overrides[@]}")
    fi
}

# Fixed, predictable directory of a stage, so later stages (and --dry-run) can name it.
stage_dir() { echo "$OUT_ROOT/$EXPERIMENT/$1"; }

# Comma-joined list of the arguments: join a b c -> a,b,c
join() {
    local IFS=,
    echo "$*"
}

want_stage() { [[ -z "$STAGES" || ",$STAGES," == *",$1,"* ]]; }

# Print one argument so that a shell (and Python's shlex) reads it back unchanged.
quote() {
    if [[ "$1" =~ ^[A-Za-z0-9_./=:,+@%-]+$ ]]; then
        printf '%s' "$1"
    else
        printf "'%s'" "${1//\'/\'\\\'\'}"
    fi
}

print_cmd() {
    local first=1 a
    for a in "$@"; do
        ((first)) || printf ' '
        quote "$a"
        first=0
    done
    printf '\n'
}

# Apps that build the simulation (have the env/logger groups).
sim_app() { [[ "$1" == train.py || "$1" == pws.py || "$1" == rollout.py || "$1" == sample.py ]]; }

launcher_overrides() {
    local app="$1"
    case "$LAUNCHER" in
        local)
            printf '%s\n' "hydra/launcher=local" "hydra.launcher.n_jobs=$N_JOBS"
            if ((N_JOBS > 1 && ! ONE_JOB)); then
                echo "torch_threads=1"
                if sim_app "$app"; then echo "env.physics_threads=1"; fi
                if [[ "$app" == train.py ]]; then echo "update_threads=1"; fi
            fi
            ;;
        slurm)
            printf '%s\n' "hydra/launcher=slurm" "hydra.launcher.cpus_per_task=$CPUS"
            if sim_app "$app"; then echo "env.physics_threads=$CPUS"; fi
            if [[ "$app" == train.py ]]; then echo "update_threads=$CPUS"; fi
            ;;
        ray)
            printf '%s\n' "hydra/launcher=ray" "hydra.launcher.ray.remote.num_cpus=$CPUS"
            if [[ -n "$RAY_ADDRESS_ARG" ]]; then echo "hydra.launcher.ray.init.address=$RAY_ADDRESS_ARG"; fi
            if sim_app "$app"; then echo "env.physics_threads=$CPUS"; fi
            if [[ "$app" == train.py ]]; then echo "update_threads=$CPUS"; fi
            ;;
    esac
}

logger_overrides() {
    local app="$1" stage="$2"
    sim_app "$app" || return 0
    if ((WANDB)); then
        printf '%s\n' "logger=wandb" "logger.wandb.group=$EXPERIMENT" "logger.wandb.job_type=$stage"
    else
        echo "logger=csv"
    fi
}

# Run (or print) a command; a failing command marks its stage failed and the script goes on.
run_cmd() {
    local stage="$1"
    shift
    if ((DRY_RUN)); then
        print_cmd "$@"
        return 0
    fi
    echo "+ $(print_cmd "$@")" >&2
    if ! "$@"; then
        echo "$(basename "$0"): stage '$stage' failed (a failed job is listed in the report); going on" >&2
        FAILED_STAGES+=("$stage")
    fi
}

# multirun STAGE APP OVERRIDES...: python APP -m OVERRIDES <launcher> <threads> <logger> hydra.sweep.dir=<stage dir>
multirun() {
    local stage="$1" app="$2"
    shift 2
    want_stage "$stage" || return 0
    local -a extra
    mapfile -t extra < <(launcher_overrides "$app"; logger_overrides "$app" "$stage")
    run_cmd "$stage" "$PYTHON" "$app" -m "$@" "${extra[@]}" "hydra.sweep.dir=$(stage_dir "$stage")"
}

# multirun_one STAGE APP OVERRIDES...: a one-job sweep (runs on the launcher; keeps the app's threads)
multirun_one() {
    ONE_JOB=1
    multirun "$@"
    ONE_JOB=0
}

# single STAGE APP OVERRIDES...: one local run (report.py) in hydra.run.dir=<stage dir>
single() {
    local stage="$1" app="$2"
    shift 2
    want_stage "$stage" || return 0
    run_cmd "$stage" "$PYTHON" "$app" "$@" "hydra.run.dir=$(stage_dir "$stage")"
}

finish() {
    if ((${#FAILED_STAGES[@]})); then
        echo "$(basename "$0"): failed stages: ${FAILED_STAGES[*]} (see $(stage_dir report)/report.json)" >&2
        exit 1
    fi
}
