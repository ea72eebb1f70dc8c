"""Library side of ``report.py``: gather Hydra sweep directories into the paper's tables and figures.

A sweep directory holds one job directory per Hydra job (the parent of ``.hydra/config.yaml``)
and ``multirun.yaml``, from which the expected jobs are recomputed with Hydra's own sweep
expansion, so a job that never started is listed as ``missing``, not silently absent.
Job status: ``job_status.json`` (written by the contained launchers, exoplore/hydra_launchers.py)
when present; otherwise ``ok`` if the job left a result file (:data:`RESULT_FILES`), else
``missing`` (killed, still running, or run by a launcher that leaves no status).

What is read from a job directory, when present:
``logs/scalars/<metric>.csv`` (TorchRL CSVLogger, rows ``step,value``; ``<metric>`` may have
``/``), ``pws.json`` (evalPWS), ``optimum.csv`` + ``summary.json`` (optimize.py),
``measures.csv`` + ``summary.json`` (rollout.py / sample.py).

What :func:`build_report` writes (only the parts the results allow; the rest are listed in
``report.json`` under ``skipped`` with the reason):
``sweep_summary.csv`` (one row per job: sweep, job, num, status, error, overrides, labels,
final metrics ``final/<metric>``, ``pws``, ``summary/<key>``), ``curves/<metric>.png|.csv``
(training curves across jobs), ``mee_selection*.csv|png`` (PWS per (alpha, beta), Alg. 1),
``optimum_table.csv`` + ``optimum_vs_speed.png`` (optimal kappa, dt per speed and label),
``hei_vs_speed.png|.csv`` (RMS moment, assistive / resistive power vs speed per label), and
``report.json``.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import re
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from omegaconf import MISSING, DictConfig, OmegaConf

from exoplore.hydra_launchers import JOB_STATUS_FILE
from exoplore.tables import write_rows

log = logging.getLogger(__name__)

RESULT_FILES = ("generator.pt", "pws.json", "optimum.csv", "measures.csv", "summary.json", "selection.json")
SCALARS_DIR = Path("logs") / "scalars"
STATUSES = ("ok", "failed", "missing", "interrupted")


@dataclass
class JobRecord:
    sweep: Path
    job: str  # job directory name ("" for a missing job)
    num: int | None
    overrides: list[str]
    status: str
    error: str | None = None
    config: DictConfig | None = None
    choices: dict[str, str] = field(default_factory=dict)
    path: Path | None = None

    def file(self, name: str) -> Path | None:
        p = None if self.path is None else self.path / name
        return p if p is not None and p.exists() else None


def _natural_key(text: str) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", text)]


def job_dirs(sweep_dir: Path) -> list[Path]:
    """Job directories under ``sweep_dir`` (parents of ``.hydra/config.yaml``), naturally sorted."""
    return sorted(
        (p.parent.parent for p in sweep_dir.rglob(".hydra/config.yaml")),
        key=lambda p: _natural_key(str(p.relative_to(sweep_dir))),
    )


def expected_jobs(sweep_dir: Path) -> list[list[str]] | None:
    """The job override lists of the sweep recorded in ``multirun.yaml`` (Hydra's BasicSweeper
    expansion, in job-number order), or None when there is no readable ``multirun.yaml``."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    path = sweep_dir / "multirun.yaml"
    if not path.is_file():
        return None
    try:
        task = list(OmegaConf.load(path).hydra.overrides.task)
        parsed = OverridesParser.create().parse_overrides(task)
        batches = BasicSweeper.split_arguments(parsed, max_batch_size=None)
    except Exception as err:  # a hand-edited or foreign multirun.yaml: say so, go on without it
        log.warning("%s: cannot expand the sweep (%s); missing jobs are not detected", path, err)
        return None
    return [list(job) for batch in batches for job in batch]


def _job_status(job: Path) -> tuple[str, str | None]:
    status_file = job / JOB_STATUS_FILE
    if status_file.is_file():
        try:
            doc = json.loads(status_file.read_text())
            status = str(doc.get("status", "missing"))
            return (status if status in STATUSES else "failed"), doc.get("error")
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            return "failed", f"unreadable {JOB_STATUS_FILE}: {err}"
    if any((job / name).exists() for name in RESULT_FILES):
        return "ok", None
    return "missing", "no result file and no job status (killed, still running, or never finished)"


def read_job(sweep_dir: Path, job: Path) -> JobRecord:
    hydra_dir = job / ".hydra"
    config = OmegaConf.load(hydra_dir / "config.yaml")
    overrides = (
        list(OmegaConf.load(hydra_dir / "overrides.yaml")) if (hydra_dir / "overrides.yaml").is_file() else []
    )
    choices, num = {}, None
    if (hydra_dir / "hydra.yaml").is_file():
        hcfg = OmegaConf.load(hydra_dir / "hydra.yaml").hydra
        choices = {k: str(v) for k, v in hcfg.runtime.choices.items() if not str(k).startswith("hydra/")}
        num = OmegaConf.select(hcfg, "job.num", default=None)
    status, error = _job_status(job)
    return JobRecord(
        sweep=sweep_dir,
        job=str(job.relative_to(sweep_dir)),
        num=None if num is None else int(num),
        overrides=[str(o) for o in overrides],
        status=status,
        error=error,
        config=config,
        choices=choices,
        path=job,
    )


def gather(sweep_dir: str | Path) -> list[JobRecord]:
    """Every job of one sweep: the job directories found, plus a ``missing`` row per expected
    job number that has no directory."""
    sweep = Path(sweep_dir)
    if not sweep.is_dir():
        raise FileNotFoundError(f"sweep directory {str(sweep)!r} does not exist")
    records = [read_job(sweep, job) for job in job_dirs(sweep)]
    expected = expected_jobs(sweep)
    if expected is not None:
        seen = {r.num for r in records}
        for num, overrides in enumerate(expected):
            if num not in seen:
                records.append(
                    JobRecord(
                        sweep=sweep,
                        job="",
                        num=num,
                        overrides=overrides,
                        status="missing",
                        error="no job directory (never started)",
                    )
                )
    return sorted(records, key=lambda r: (r.num is None, r.num if r.num is not None else 0, r.job))


# ------------------------------------------------------------------------------------------ reading
def read_scalars(job: Path) -> dict[str, np.ndarray]:
    """``{metric: (n, 2) array of step, value}`` from a TorchRL CSVLogger run (``logs/scalars``)."""
    root = job / SCALARS_DIR
    out: dict[str, np.ndarray] = {}
    for path in sorted(root.rglob("*.csv")) if root.is_dir() else []:
        rows = []
        with path.open(newline="") as fh:
            for row in csv.reader(fh):
                try:
                    rows.append((float(row[0]), float(row[1])))
                except (ValueError, IndexError):  # a header or a line cut by a kill
                    continue
        if rows:
            out[str(path.relative_to(root).with_suffix(""))] = np.asarray(rows, dtype=float)
    return out


def _read_json(path: Path | None) -> dict:
    if path is None:
        return {}
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, OSError) as err:
        log.warning("%s: unreadable (%s)", path, err)
        return {}
    return doc if isinstance(doc, dict) else {}


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _float(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def swept_keys(records: Sequence[JobRecord]) -> list[str]:
    """Keys swept in the sweeps of ``records`` (``a=1,2``, ``range(..)``, ``choice(..)`` ...)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser, keys = OverridesParser.create(), []
    for sweep in dict.fromkeys(r.sweep for r in records):
        path = sweep / "multirun.yaml"
        if not path.is_file():
            continue
        try:
            for o in parser.parse_overrides(list(OmegaConf.load(path).hydra.overrides.task)):
                if o.is_sweep_override() and o.key_or_group not in keys:
                    keys.append(o.key_or_group)
        except Exception:  # unreadable sweep: no default labels from it
            continue
    return keys


def source_record(rec: JobRecord) -> JobRecord | None:
    """The training job a rollout/sample/pws job evaluated (its ``generator``'s job directory)."""
    gen = None if rec.config is None else OmegaConf.select(rec.config, "generator", default=None)
    if not gen:
        return None
    job = Path(str(gen)).parent
    if not (job / ".hydra" / "config.yaml").is_file():
        return None
    return read_job(job.parent, job)


def label_value(rec: JobRecord, key: str, _depth: int = 0) -> str:
    """A job's value of ``key``: a group choice, else a config value, else its generator's job's."""
    if key in rec.choices:
        return rec.choices[key]
    if rec.config is not None:
        value = OmegaConf.select(rec.config, key, default=None)
        if value is not None and key != "generator":
            return str(OmegaConf.to_container(value) if OmegaConf.is_config(value) else value)
    for o in rec.overrides:  # a missing job: only its overrides are known
        k, _, v = o.partition("=")
        if k.lstrip("+~") == key and key != "generator":
            return v
    src = source_record(rec) if _depth == 0 else None
    if src is not None:
        return src.job if key == "generator" else label_value(src, key, _depth=1)
    return ""


def job_label(rec: JobRecord, keys: Sequence[str]) -> str:
    parts = [f"{k}={label_value(rec, k)}" for k in keys]
    return ",".join(parts) if parts else (rec.job or f"job {rec.num}")


# ------------------------------------------------------------------------------------------- tables
def summary_rows(records: Sequence[JobRecord], keys: Sequence[str]) -> list[dict[str, Any]]:
    """One row per job: identity, status, labels and final metrics."""
    rows = []
    for r in records:
        row: dict[str, Any] = {
            "sweep": str(r.sweep),
            "job": r.job,
            "num": "" if r.num is None else r.num,
            "status": r.status,
            "error": r.error or "",
            "overrides": " ".join(r.overrides),
        }
        row.update({k: label_value(r, k) for k in keys})
        if r.path is not None:
            for metric, arr in read_scalars(r.path).items():
                row[f"final/{metric}"] = float(arr[-1, 1])
                row["final_step"] = max(int(arr[-1, 0]), int(row.get("final_step", 0) or 0))
            pws = _read_json(r.file("pws.json"))
            if "pws" in pws:
                row["pws"], row["cot_min"] = _float(pws.get("pws")), _float(pws.get("cot_min"))
            for k, v in _read_json(r.file("summary.json")).items():
                if isinstance(v, (int, float)) and not isinstance(v, bool):
                    row[f"summary/{k}"] = v
        rows.append(row)
    return rows


def _safe_name(metric: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", metric)


def plot_training_curves(
    records: Sequence[JobRecord], keys: Sequence[str], metrics: Sequence[str] | None, out_dir: Path
) -> dict[str, Path]:
    """One figure per metric, one line per job (``curves/<metric>.png`` and the plotted ``.csv``).

    ``metrics=None`` plots every metric any job logged."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    series: dict[str, dict[str, np.ndarray]] = defaultdict(dict)
    for r in records:
        if r.path is None:
            continue
        for metric, arr in read_scalars(r.path).items():
            series[metric][job_label(r, keys) if keys else r.job] = arr
    wanted = sorted(series) if metrics is None else [m for m in metrics if m in series]
    files = {}
    for metric in wanted:
        fig = Figure(figsize=(5.5, 3.6), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.subplots()
        rows = []
        for label, arr in series[metric].items():
            ax.plot(arr[:, 0], arr[:, 1], lw=1.2, label=label)
            rows += [[label, s, v] for s, v in arr]
        ax.set(xlabel="PPO iteration", ylabel=metric, title=metric)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
        png = out_dir / "curves" / f"{_safe_name(metric)}.png"
        png.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(png, dpi=120)
        with png.with_suffix(".csv").open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["job", "step", "value"])
            w.writerows(rows)
        files[metric] = png
    return files


def optimum_rows(records: Sequence[JobRecord], keys: Sequence[str]) -> list[dict[str, Any]]:
    """optimize.py's ``optimum.csv`` of every job, one row per (job, speed), with the job's labels
    and its ``conditions`` (e.g. the pathology severity the optimum is for)."""
    rows = []
    for r in records:
        path = r.file("optimum.csv")
        if path is None:
            continue
        conditions = OmegaConf.select(r.config, "conditions", default=None) if r.config is not None else None
        conditions = (
            OmegaConf.to_container(conditions) if OmegaConf.is_config(conditions) else (conditions or {})
        )
        for row in _read_csv(path):
            rows.append(
                {
                    "job": r.job,
                    "label": job_label(r, keys),
                    **{k: label_value(r, k) for k in keys},
                    **{f"condition/{k}": v for k, v in conditions.items()},
                    **{k: _float(v) for k, v in row.items()},
                }
            )
    return rows


def plot_optima(rows: Sequence[dict[str, Any]], out_dir: Path) -> Path:
    from exoplore.optimize.figures import plot_optimum_vs_speed

    runs: dict[str, SimpleNamespace] = {}
    for label in dict.fromkeys(r["label"] for r in rows):
        sel = sorted((r for r in rows if r["label"] == label), key=lambda r: r["speed"])
        runs[label] = SimpleNamespace(
            **{
                k: np.array([r[k] for r in sel])
                for k in ("speed", "stride_ratio", "cadence_ratio", "kappa", "delay", "cot")
            }
        )
        runs[label].speeds = runs[label].speed
    return plot_optimum_vs_speed(
        runs, out_dir / "optimum_vs_speed.png", out_dir / "optimum_vs_speed_plot.csv"
    )


def hei_conditions(
    records: Sequence[JobRecord], keys: Sequence[str], speed_decimals: int = 2
) -> dict[str, dict[str, np.ndarray]]:
    """Per label: mean RMS assist moment and mean assistive / resistive power over the valid
    rollouts (``measures.csv``) at each commanded speed (rounded to ``speed_decimals`` m/s)."""
    from exoplore.analysis.figures import HEI_VARIABLES

    pooled: dict[str, dict[float, list[list[float]]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        path = r.file("measures.csv")
        if path is None:
            continue
        for row in _read_csv(path):
            if str(row.get("valid", "")).lower() not in ("true", "1") or "commanded_speed" not in row:
                continue
            values = [_float(row.get(k)) for k in HEI_VARIABLES]
            if all(math.isfinite(v) for v in values):
                speed = round(_float(row["commanded_speed"]), speed_decimals)
                pooled[job_label(r, keys)][speed].append(values)
    out = {}
    for label, by_speed in pooled.items():
        speeds = sorted(by_speed)
        means = np.array([np.mean(by_speed[v], axis=0) for v in speeds])
        out[label] = {"speed": np.array(speeds), **{k: means[:, i] for i, k in enumerate(HEI_VARIABLES)}}
    return out


# ---------------------------------------------------------------------------------------------- app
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
        raise ValueError(f"sweeps={', '.join(empty)} holds no Hydra job (no <job>/.hydra/config.yaml and no "
                         "multirun.yaml); give the directory of a sweep (e.g. outputs/multirun/DATE/TIME)")
    for s in empty:
        log.warning("sweep directory %s holds no Hydra job; reporting the others", s)
    return missing


@dataclass
class ReportConfig:
    """Root of ``conf/report.yaml`` (stored as ``report_schema``): typed, so a wrong type fails
    at composition naming the key."""

    sweeps: Any = MISSING  # a sweep dir or a list of them
    label_by: list[str] | None = None
    metrics: list[str] | None = None
    figures: bool = True
    v_real: float = 1.25

    def __post_init__(self) -> None:
        from exoplore.config import check

        check(math.isfinite(self.v_real) and self.v_real > 0, "v_real", self.v_real, "> 0 m/s")


def check_report(cfg: DictConfig) -> dict[str, Any]:
    """Every input of report.py before any work; returns :func:`build_report`'s keyword arguments."""
    obj = OmegaConf.to_object(cfg)
    check_sweeps(sweep_dirs(obj.sweeps))
    return {"sweeps": obj.sweeps, "label_by": obj.label_by, "metrics": obj.metrics, "figures": obj.figures,
            "v_real": float(obj.v_real)}


def register_report_schema() -> None:
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="report_schema", node=ReportConfig)


def build_report(
    sweeps: str | Path | Sequence[str | Path],
    out_dir: str | Path,
    label_by: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
    figures: bool = True,
    v_real: float = 1.25,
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

    with_pws = [r for r in records if r.file("pws.json") is not None]
    if with_pws:
        from exoplore.analysis.pws import select_mee_params, write_selection

        for sweep in dict.fromkeys(r.sweep for r in with_pws):
            try:
                selection = select_mee_params(sweep, v_real=v_real)
            except (ValueError, KeyError) as err:
                skipped[f"mee_selection:{sweep}"] = str(err)
                continue
            sub = out if len(sweep_list) == 1 else out / _safe_name(str(sweep))
            files.update({f"mee_selection:{k}": str(v) for k, v in write_selection(selection, sub).items()})
    else:
        skipped["mee_selection"] = "no job has pws.json (run pws.py select=<sweep dir>)"

    optima = optimum_rows(records, keys)
    if optima:
        files["optimum_table"] = str(write_rows(out / "optimum_table.csv", optima))
        if figures:
            files["optimum_vs_speed"] = str(plot_optima(optima, out))
    else:
        skipped["optimum_table"] = "no job has optimum.csv (optimize.py)"

    hei = hei_conditions(records, keys)
    if hei and figures:
        from exoplore.analysis.figures import plot_hei_vs_speed

        files["hei_vs_speed"] = str(plot_hei_vs_speed(hei, out / "hei_vs_speed.png")["png"])
    elif not hei:
        skipped["hei_vs_speed"] = "no job has valid rollouts in measures.csv (rollout.py)"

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
    doc = {
        "sweeps": [str(s) for s in sweep_list],
        "missing_sweeps": missing_sweeps,
        "n_jobs": len(records),
        "counts": counts,
        "label_by": keys,
        "problems": problems,
        "files": files,
        "skipped": skipped,
    }
    (out / "report.json").write_text(json.dumps(doc, indent=1, default=str))
    for p in problems:
        log.warning("%s job %s (%s): %s", p["status"], p["num"], " ".join(p["overrides"]), p["error"])
    log.info("%d jobs: %s -> %s", len(records), ", ".join(f"{v} {k}" for k, v in counts.items() if v), out)
    return doc


register_report_schema()
