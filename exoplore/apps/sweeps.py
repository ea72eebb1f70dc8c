"""Reading Hydra sweep directories for ``report.py``: the jobs, their status, results and labels.

A sweep directory holds one job directory per Hydra job (the parent of ``.hydra/config.yaml``)
and ``multirun.yaml``, from which the expected jobs are recomputed with Hydra's own sweep
expansion, so a job that never started is listed as ``missing``, not silently absent.
Job status: ``job_status.json`` (written by the contained launchers, exoplore/apps/launchers.py)
when present; otherwise ``ok`` if the job left a result file (:data:`RESULT_FILES`), else
``missing`` (killed, still running, or run by a launcher that leaves no status). A job whose
``.hydra/config.yaml`` is empty, not YAML or not a mapping is ``failed`` (its settings, and so
its labels, are unknown), whatever it left.

The CSV files are read strictly: a row with another number of fields than the header (or, in a
``logs/scalars`` file, a row that is not ``step,value`` numbers before the last one, which a kill
may cut) is a :class:`~exoplore.config.ConfigError` naming the file and line, never dropped.

What is read from a job directory, when present:
``logs/scalars/<metric>.csv`` (TorchRL CSVLogger, rows ``step,value``; ``<metric>`` may have
``/``), ``pws.json`` (evalPWS), ``optimum.csv`` + ``summary.json`` (optimize.py),
``measures.csv`` + ``summary.json`` (rollout.py / sample.py).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from exoplore.apps.launchers import JOB_STATUS_FILE
from exoplore.config import ConfigError

log = logging.getLogger(__name__)

RESULT_FILES = ("generator.pt", "pws.json", "optimum.csv", "measures.csv", "summary.json", "selection.json")
SCALARS_DIR = Path("logs") / "scalars"
STATUSES = ("ok", "failed", "missing", "interrupted")


@dataclass
class JobRecord:
    sweep: Path
    job: str  # job directory relative to the sweep (a run dir given as the sweep: its own name; "" missing)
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


def read_config(path: Path) -> tuple[DictConfig | None, str | None]:
    """A job's recorded config, or (None, why) for one that is empty, not YAML or not a mapping."""
    try:
        config = OmegaConf.load(path)
    except Exception as err:  # noqa: BLE001 - yaml and OmegaConf raise many types on bad text
        first = next((ln.strip() for ln in str(err).splitlines() if ln.strip()), type(err).__name__)
        return None, f"{path} is not YAML ({first})"
    if not isinstance(config, DictConfig):
        return None, f"{path} is not a mapping"
    if not config:
        return None, f"{path} is empty: the job's settings are unknown"
    return config, None


def read_job(sweep_dir: Path, job: Path) -> JobRecord:
    hydra_dir = job / ".hydra"
    config, bad_config = read_config(hydra_dir / "config.yaml")
    overrides = (
        list(OmegaConf.load(hydra_dir / "overrides.yaml")) if (hydra_dir / "overrides.yaml").is_file() else []
    )
    choices, num = {}, None
    if (hydra_dir / "hydra.yaml").is_file():
        hcfg = OmegaConf.load(hydra_dir / "hydra.yaml").hydra
        choices = {k: str(v) for k, v in hcfg.runtime.choices.items() if not str(k).startswith("hydra/")}
        num = OmegaConf.select(hcfg, "job.num", default=None)
    status, error = _job_status(job) if bad_config is None else ("failed", bad_config)
    return JobRecord(
        sweep=sweep_dir,
        job=job.name if job == sweep_dir else str(job.relative_to(sweep_dir)),  # not "."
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


def read_scalars(job: Path) -> dict[str, np.ndarray]:
    """``{metric: (n, 2) array of step, value}`` from a TorchRL CSVLogger run (``logs/scalars``)."""
    root = job / SCALARS_DIR
    out: dict[str, np.ndarray] = {}
    for path in sorted(root.rglob("*.csv")) if root.is_dir() else []:
        rows = []
        with path.open(newline="") as fh:
            lines = list(csv.reader(fh))
        for n, row in enumerate(lines, start=1):
            if not row:
                continue
            try:
                step, value = (float(v) for v in row)
            except ValueError:  # the header, a line cut by a kill (the last), or a malformed row
                if n in (1, len(lines)):
                    continue
                raise ConfigError(f"{path} line {n} is not 'step,value' numbers: {','.join(row)!r}") from None
            rows.append((step, value))
        if rows:
            out[str(path.relative_to(root).with_suffix(""))] = np.asarray(rows, dtype=float)
    return out


def read_json(path: Path | None) -> dict:
    if path is None:
        return {}
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, OSError) as err:
        log.warning("%s: unreadable (%s)", path, err)
        return {}
    return doc if isinstance(doc, dict) else {}


def read_csv(path: Path) -> list[dict[str, str]]:
    """The rows of a result table (measures.csv, optimum.csv); a row whose field count differs
    from the header's is a ConfigError naming the file and line (module docstring)."""
    with path.open(newline="") as fh:
        lines = list(csv.reader(fh))
    if not lines:
        return []
    header, rows = lines[0], []
    for n, row in enumerate(lines[1:], start=2):
        if not row:  # a blank line (csv.DictReader skipped them too)
            continue
        if len(row) != len(header):
            raise ConfigError(
                f"{path} line {n} has {len(row)} fields, its header {len(header)}; allowed: a table as "
                "the app wrote it (is the file cut or edited?)"
            )
        rows.append(dict(zip(header, row, strict=True)))
    return rows


def to_float(x: Any) -> float:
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


_ABSENT = object()


def knows_key(rec: JobRecord, key: str, _depth: int = 0) -> bool:
    """Whether ``key`` names something of the job (what :func:`label_value` can label it with):
    a group choice, a config key (a null value counts), an override or its generator's job's."""
    if key in rec.choices or key == "generator":
        return True
    if rec.config is not None and OmegaConf.select(rec.config, key, default=_ABSENT) is not _ABSENT:
        return True
    if any(o.partition("=")[0].lstrip("+~") == key for o in rec.overrides):
        return True
    src = source_record(rec) if _depth == 0 else None
    return src is not None and knows_key(src, key, _depth=1)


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
