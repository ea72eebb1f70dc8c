"""``report.py``: gather Hydra sweep directories into the paper's tables and figures.

The jobs of each sweep, with their status (failed and missing jobs are listed, never fatal):
exoplore/apps/sweeps.py; the tables and figures: exoplore/apps/report_tables.py.

What :func:`build_report` writes (only the parts the results allow; the rest are listed in
``report.json`` under ``skipped`` with the reason):
``sweep_summary.csv`` (one row per job: sweep, job, num, status, error, overrides, labels,
final metrics ``final/<metric>``, ``pws``, ``summary/<key>``), ``curves/<metric>.png|.csv``
(training curves across jobs), ``mee_selection*.csv|png`` (PWS per (alpha, beta), Alg. 1),
``optimum_table.csv`` + ``optimum_vs_speed.png`` (optimal kappa, dt per speed and label),
``surrogate_table.csv|md`` (each optimize.py job's surrogate fit and its agreement with the
measured landscapes it was checked against),
``hei_vs_speed.png|.csv`` (RMS moment, assistive / resistive power vs speed per label),
``exo_landscape.csv|png|md`` (CoT change vs kappa = 0 per (gait, kappa, delay), mean +- SE over the
rollout.py jobs with a kappa = 0 row, e.g. one job per ``rollout.phase0``, with metabolic power,
speed and the CoT change at matched speed), ``hei_response.csv|png|md``,
``hei_response_folds.csv|md`` and ``hei_response_paper.csv|md`` (the exo moment and power against
delay per generator and speed, their fold changes, beside the paper's numbers;
exoplore/analysis/hei_response.py), ``severity_bins.csv`` + ``severity_bins/<job>.png`` (a
pathological training's adaptive sampler per severity bin: episode length and draw probability
against iteration, the study's budget rule; exoplore/analysis/severity_bins.py), and ``report.json``.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from exoplore.analysis.exo_landscape import exo_landscape, landscape_markdown, plot_exo_landscape
from exoplore.analysis.pws import select_mee_params, write_selection
from exoplore.analysis.references import PWS_HUMAN
from exoplore.analysis.severity_bins import LENGTH as BIN_LENGTH
from exoplore.analysis.severity_bins import (
    bin_table,
    budget_iteration,
    budget_reached,
    plot_severity_bins,
    severity_edges,
)
from exoplore.apps.cli import task_overrides
from exoplore.apps.common import run_dir
from exoplore.apps.report_tables import (
    hei_conditions,
    optimum_rows,
    plot_optima,
    plot_training_curves,
    safe_name,
    summary_rows,
    surrogate_markdown,
    surrogate_rows,
)
from exoplore.apps.sweeps import (
    STATUSES,
    JobRecord,
    expected_jobs,
    gather,
    job_dirs,
    job_label,
    knows_key,
    read_csv,
    read_scalars,
    swept_keys,
)
from exoplore.config import check, typed_object
from exoplore.tables import write_rows

log = logging.getLogger(__name__)

# the training curves report.py draws by default (those of them the jobs logged)
CURVE_METRICS = (
    "train/reward",
    "train/episode_length_s",
    "train/velocity_error",
    "reward_terms/energy",
    "reward_terms/hei",
    "mcn/loss_imr",
    "mcn/relative_torque_error",
    "ppo/kl",
    "ppo/explained_variance",
)


@dataclass
class ReportConfig:
    """Root of ``conf/report.yaml`` (stored as ``report_schema``): typed, so a wrong type fails
    at composition naming the key."""

    sweeps: Any = MISSING  # a sweep dir or a list of them
    # keys naming a job in tables and legends (a group choice or a config key, looked up in the
    # generator's training job for rollouts); None: the swept keys
    label_by: list[str] | None = None
    metrics: list[str] | None = field(default_factory=lambda: list(CURVE_METRICS))  # None: every logged one
    figures: bool = True
    v_real: float = PWS_HUMAN  # m/s, the human PWS of the (alpha, beta) selection

    def __post_init__(self) -> None:
        check(math.isfinite(self.v_real) and self.v_real > 0, "v_real", self.v_real, "> 0 m/s")


def sweep_dirs(sweeps: Any) -> list[str | Path]:
    """``sweeps`` as a list (one directory or several)."""
    return [sweeps] if isinstance(sweeps, (str, Path)) else list(sweeps)


def check_sweeps(sweep_list: Sequence[str | Path]) -> list[str]:
    """The sweep directories that do not exist yet (a later stage: tolerated while another one
    exists); an error when none exists or none holds a job (a report of 0 jobs is a mistake)."""
    if not sweep_list:
        raise ValueError("sweeps=[] is not allowed; give one or more sweep directories")
    missing = [str(s) for s in sweep_list if not Path(s).is_dir()]
    if len(missing) == len(sweep_list):
        raise FileNotFoundError(f"no sweep directory exists: sweeps={', '.join(missing)}")
    present = [Path(s) for s in sweep_list if str(s) not in missing]
    empty = [str(s) for s in present if not job_dirs(s) and not expected_jobs(s)]
    if len(empty) == len(present):
        raise ValueError(
            f"sweeps={', '.join(empty)} holds no Hydra job (no <job>/.hydra/config.yaml and no "
            "multirun.yaml); give the directory of a sweep (e.g. outputs/multirun/DATE/TIME)"
        )
    for s in empty:
        log.warning("sweep directory %s holds no Hydra job; reporting the others", s)
    return missing


def check_names(
    records: Sequence[JobRecord], label_by: Sequence[str] | None, metrics: Sequence[str] | None
) -> None:
    """Every ``label_by`` key names something of at least one job (a group choice, a config key,
    an override, its generator's job's) and every ``metrics`` entry a metric some job logged:
    an unknown one would only give empty labels or no curve. ``metrics=None`` skips its check
    (the default list draws those of its metrics that were logged)."""
    unknown = [k for k in label_by or () if not any(knows_key(r, k) for r in records)]
    check(
        not unknown,
        "label_by",
        list(label_by or ()),
        f"config keys or groups of the jobs (not {', '.join(unknown)}), e.g. "
        f"{', '.join(swept_keys(records)) or 'seed'}",
    )
    if metrics is None:
        return
    logged = sorted({m for r in records if r.path is not None for m in read_scalars(r.path)})
    unknown = [m for m in metrics if m not in logged]
    check(
        not unknown,
        "metrics",
        list(metrics),
        f"metrics the jobs logged (not {', '.join(unknown)}): "
        f"{', '.join(logged) or 'none (no logs/scalars)'}",
    )


def check_report(cfg: DictConfig) -> dict[str, Any]:
    """Every input of report.py before any work; returns :func:`build_report`'s keyword arguments."""
    obj = typed_object(cfg)
    sweeps = sweep_dirs(obj.sweeps)
    missing = check_sweeps(sweeps)
    given = {o.partition("=")[0].lstrip("+~") for o in task_overrides()}  # the command line's keys
    metrics = obj.metrics if "metrics" in given else None
    if obj.label_by or metrics is not None:
        check_names([r for s in sweeps if str(s) not in missing for r in gather(s)], obj.label_by, metrics)
    return {
        "sweeps": obj.sweeps,
        "label_by": obj.label_by,
        "metrics": obj.metrics,
        "figures": obj.figures,
        "v_real": float(obj.v_real),
    }


def build_report(
    sweeps: str | Path | Sequence[str | Path],
    out_dir: str | Path,
    label_by: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
    figures: bool = True,
    v_real: float = PWS_HUMAN,
) -> dict[str, Any]:
    """Gather ``sweeps`` into tables and figures under ``out_dir``; returns what ``report.json`` holds."""
    sweep_list = sweep_dirs(sweeps)
    missing_sweeps = check_sweeps(sweep_list)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for s in missing_sweeps:  # e.g. a stage that has not run yet: listed, the rest is reported
        log.warning("sweep directory %s does not exist; reporting the others", s)
    records = [rec for s in sweep_list if str(s) not in missing_sweeps for rec in gather(s)]
    keys = list(label_by) if label_by else swept_keys(records)
    files: dict[str, str] = {}
    skipped: dict[str, str] = {}

    files["summary"] = str(write_rows(out / "sweep_summary.csv", summary_rows(records, keys)))
    if figures:
        curves = plot_training_curves(records, keys, metrics, out)
        files.update({f"curve:{m}": str(p) for m, p in curves.items()})
        if not curves:
            skipped["curves"] = "no job has logs/scalars (csv logger) for the requested metrics"
    add_selection(records, len(sweep_list) == 1, v_real, out, files, skipped)
    add_optima(records, keys, figures, out, files, skipped)
    add_surrogates(records, out, files, skipped)
    add_hei(records, keys, figures, out, files, skipped)
    add_exo_landscape(records, figures, out, files, skipped)
    add_hei_response(records, figures, out, files, skipped)
    add_severity_bins(records, keys, figures, out, files)

    doc = report_doc(records, sweep_list, missing_sweeps, keys, files, skipped)
    (out / "report.json").write_text(json.dumps(doc, indent=1, default=str))
    for p in doc["problems"]:
        log.warning("%s job %s (%s): %s", p["status"], p["num"], " ".join(p["overrides"]), p["error"])
    log.info(
        "%d jobs: %s -> %s", len(records), ", ".join(f"{v} {k}" for k, v in doc["counts"].items() if v), out
    )
    return doc


def add_selection(
    records: Sequence[JobRecord],
    one_sweep: bool,
    v_real: float,
    out: Path,
    files: dict[str, str],
    skipped: dict[str, str],
) -> None:
    """Alg. 1 (MEE selection) of every sweep whose jobs have pws.json (a sub-folder per sweep
    when there are several)."""
    with_pws = [r for r in records if r.file("pws.json") is not None]
    if not with_pws:
        skipped["mee_selection"] = "no job has pws.json (run pws.py select=<sweep dir>)"
        return
    for sweep in dict.fromkeys(r.sweep for r in with_pws):
        try:
            selection = select_mee_params(sweep, v_real=v_real)
        except (ValueError, KeyError) as err:
            skipped[f"mee_selection:{sweep}"] = str(err)
            continue
        sub = out if one_sweep else out / safe_name(str(sweep))
        files.update({f"mee_selection:{k}": str(v) for k, v in write_selection(selection, sub).items()})


def add_optima(
    records: Sequence[JobRecord],
    keys: Sequence[str],
    figures: bool,
    out: Path,
    files: dict[str, str],
    skipped: dict[str, str],
) -> None:
    """The optimum table of the optimize.py jobs and its figure."""
    optima = optimum_rows(records, keys)
    if not optima:
        skipped["optimum_table"] = "no job has optimum.csv (optimize.py)"
        return
    files["optimum_table"] = str(write_rows(out / "optimum_table.csv", optima))
    if figures:
        files["optimum_vs_speed"] = str(plot_optima(optima, out))


def add_surrogates(
    records: Sequence[JobRecord], out: Path, files: dict[str, str], skipped: dict[str, str]
) -> None:
    """The surrogate table of the optimize.py jobs (fit and agreement with measured landscapes)."""
    rows = surrogate_rows(records)
    if not rows:
        skipped["surrogate_table"] = "no job has a surrogate summary.json (optimize.py)"
        return
    files["surrogate_table"] = str(write_rows(out / "surrogate_table.csv", rows))
    (out / "surrogate_table.md").write_text(surrogate_markdown(rows))
    files["surrogate_table_md"] = str(out / "surrogate_table.md")


def add_hei(
    records: Sequence[JobRecord],
    keys: Sequence[str],
    figures: bool,
    out: Path,
    files: dict[str, str],
    skipped: dict[str, str],
) -> None:
    """Assist moment and power against speed from the rollout.py jobs."""
    hei = hei_conditions(records, keys)
    if hei and figures:
        from exoplore.analysis.figures import plot_hei_vs_speed

        files["hei_vs_speed"] = str(plot_hei_vs_speed(hei, out / "hei_vs_speed.png")["png"])
    elif not hei:
        skipped["hei_vs_speed"] = "no job has valid rollouts in measures.csv (rollout.py)"


def add_exo_landscape(
    records: Sequence[JobRecord],
    figures: bool,
    out: Path,
    files: dict[str, str],
    skipped: dict[str, str],
) -> None:
    """CoT change against each job's own kappa = 0 row over (kappa, delay), averaged over the
    rollout.py jobs that have such a grid (exoplore/analysis/exo_landscape.py). A job whose
    measures.csv is malformed is left out and listed under ``skipped``."""
    tables, sources = [], []
    for r in records:
        path = r.file("measures.csv")
        rows = read_csv(path) if path is not None else []
        try:
            if not exo_landscape([rows]):  # no valid kappa = 0 and kappa > 0 rows at one gait
                continue
        except ValueError as err:
            skipped[f"exo_landscape:{r.sweep}/{r.job}"] = str(err)
            continue
        tables.append(rows)
        sources.append(r)
    if not tables:
        skipped["exo_landscape"] = (
            "no job has a measures.csv with a kappa = 0 row and a kappa > 0 row at the same gait "
            "(rollout.py samples=[{kappa: 0, ...}, {kappa: 8, ...}])"
        )
        return
    generators = {
        str(OmegaConf.select(r.config, "generator", default="")) for r in sources if r.config is not None
    }
    if len(generators) > 1:
        log.warning(
            "exo_landscape pools the rollouts of %d generators: %s", len(generators), sorted(generators)
        )
    unit = cot_unit_of(sources)
    # not empty: each table alone gives rows; the absolute CoT columns are in the rollouts' unit
    rows = [{**row, "cot_per_kg_unit": unit} for row in exo_landscape(tables)]
    if figures:  # the PNG and, beside it, the same table
        paths = plot_exo_landscape(rows, out / "exo_landscape.png")
        files["exo_landscape"], files["exo_landscape_png"] = str(paths["csv"]), str(paths["png"])
    else:
        files["exo_landscape"] = str(write_rows(out / "exo_landscape.csv", rows))
    md = out / "exo_landscape.md"
    md.write_text(landscape_markdown(rows, unit))
    files["exo_landscape_md"] = str(md)


def add_severity_bins(
    records: Sequence[JobRecord], keys: Sequence[str], figures: bool, out: Path, files: dict[str, str]
) -> None:
    """Per pathological training job with an adaptive severity sampler: one row per severity bin
    (its last-window episode length and probability, whether the budget rule holds) and a figure."""
    rows = []
    for r in records:
        scalars = read_scalars(r.path) if r.path is not None and r.config is not None else {}
        if not any(k.startswith(f"{BIN_LENGTH}/") for k in scalars):  # healthy or not adaptive
            continue
        edges = severity_edges(r.config.pathology)
        table = bin_table(scalars, edges)
        label = job_label(r, keys) if keys else r.job
        reached, since = budget_reached(table), budget_iteration(scalars, edges)
        rows += [{"job": label, **row, "budget_reached": reached, "budget_iteration": since} for row in table]
        if figures:
            png = out / "severity_bins" / f"{safe_name(label)}.png"
            files[f"severity_bins:{label}"] = str(plot_severity_bins(scalars, edges, png, title=label))
    if rows:
        files["severity_bins"] = str(write_rows(out / "severity_bins.csv", rows))


def cot_unit_of(records: Sequence[JobRecord]) -> str:
    """The CoT unit of rollout.py jobs from the ``mee`` of their ``.hydra/config.yaml`` (the model the
    rollouts used: the app's with ``groups_from_app=[mee]``, else the generator's)."""
    from exoplore.mee.base import cot_unit

    names = {
        str(OmegaConf.select(r.config, "mee.name", default="alpha_beta"))
        if r.config is not None
        else "alpha_beta"
        for r in records
    }
    if len(names) != 1:
        return "mixed metabolic-model units"
    try:
        return cot_unit(names.pop())
    except (KeyError, ValueError):
        return "metabolic-model units/kg/m"


def add_hei_response(
    records: Sequence[JobRecord],
    figures: bool,
    out: Path,
    files: dict[str, str],
    skipped: dict[str, str],
) -> None:
    """The HEI response (exoplore/analysis/hei_response.py) of the rollout.py jobs that have rows at
    kappa = 8 N m and two or more of its delays, grouped by generator (one job per start phase)."""
    from exoplore.analysis import hei_response as hr
    from exoplore.apps.sweeps import to_float

    by_generator: dict[str, list[list[dict[str, str]]]] = {}
    sources = []
    for r in records:
        path = r.file("measures.csv")
        rows = read_csv(path) if path is not None else []
        delays = {
            round(to_float(row.get("delay")), 9) for row in rows if to_float(row.get("kappa")) == hr.KAPPA
        }
        if len(delays & {round(d, 9) for d in hr.DELAYS}) < 2:
            continue
        generator = str(OmegaConf.select(r.config, "generator", default="")) if r.config is not None else ""
        by_generator.setdefault(hr.generator_label(generator or r.job), []).append(rows)
        sources.append(r)
    if not by_generator:
        skipped["hei_response"] = (
            f"no job has rows at kappa = {hr.KAPPA:g} N m and two of the delays {list(hr.DELAYS)} s "
            "(launchers/hei_ablation.sh, launchers/results.sh --stages hei_response)"
        )
        return
    try:
        rows = hr.hei_response(by_generator)
    except ValueError as err:
        skipped["hei_response"] = str(err)
        return
    if not rows:
        skipped["hei_response"] = "no kappa > 0 row has a valid kappa = 0 row at its gait in the same job"
        return
    folds = hr.fold_changes(rows)
    comparison = hr.paper_comparison(folds)
    if figures:
        files["hei_response_png"] = str(hr.plot_hei_response(rows, out / "hei_response.png")["png"])
    unit = cot_unit_of(sources)  # of the absolute CoT columns
    files["hei_response"] = str(
        write_rows(out / "hei_response.csv", [{**r, "cot_per_kg_unit": unit} for r in rows])
    )
    files["hei_response_folds"] = str(write_rows(out / "hei_response_folds.csv", folds))
    files["hei_response_paper"] = str(write_rows(out / "hei_response_paper.csv", comparison))
    for name, text in (
        ("hei_response.md", hr.response_markdown(rows, unit)),
        ("hei_response_folds.md", hr.folds_markdown(folds)),
        ("hei_response_paper.md", hr.comparison_markdown(comparison)),
    ):
        (out / name).write_text(text)
        files[name.replace(".", "_")] = str(out / name)


def report_doc(
    records: Sequence[JobRecord],
    sweep_list: Sequence[str | Path],
    missing_sweeps: list[str],
    keys: list[str],
    files: dict[str, str],
    skipped: dict[str, str],
) -> dict[str, Any]:
    """What report.json holds: the sweeps, job counts by status, the jobs that are not ok, the files."""
    counts = {s: sum(r.status == s for r in records) for s in STATUSES}
    problems = [
        {
            "sweep": str(r.sweep),
            "job": r.job,
            "num": r.num,
            "status": r.status,
            "error": r.error,
            "overrides": r.overrides,
        }
        for r in records
        if r.status != "ok"
    ]
    return {
        "sweeps": [str(s) for s in sweep_list],
        "missing_sweeps": missing_sweeps,
        "n_jobs": len(records),
        "counts": counts,
        "label_by": keys,
        "problems": problems,
        "files": files,
        "skipped": skipped,
    }


def work(_: DictConfig, kwargs: dict[str, Any]) -> dict[str, Any]:
    """The ``report.py`` task's work on :func:`check_report`'s result: the report into the Hydra run dir."""
    return build_report(out_dir=run_dir(), **kwargs)


ConfigStore.instance().store(name="report_schema", node=ReportConfig)
