"""Experiment tracking: one small interface over TorchRL's CSV and wandb loggers.

Every app (train, sample, optimize, pws, report) opens a :class:`Tracker` for its Hydra job:
``csv`` writes one file per metric under ``<run dir>/logs/``; ``wandb`` runs offline by
default (``logger.wandb.mode``), one run per Hydra job, grouped by the sweep, with the resolved
config; ``none`` records nothing. ``close()`` (or leaving the ``with`` block, also on an
exception) always finishes the wandb run so an offline run is complete on disk.

Resumed runs (``resume_step``): a run killed after its last checkpoint logged iterations that
the resumed run logs again, so :func:`truncate_scalar_logs` first cuts every CSV back to the
resumed step (one row per finished iteration, steps increasing). A wandb offline file cannot be
rewritten; instead every run dir keeps one wandb run id (``wandb/exoplore_run_id``), logs one
history row per step (wandb's ``_step`` = the iteration) and a resumed attempt starts with
``resume_from=<id>?_step=<step>``, so ``wandb sync`` of the offline runs, oldest first, lets the
server rewind the run to that step before the new rows (wandb's "rewind"; the offline files of
the killed attempt still hold its extra rows).
"""

from __future__ import annotations

import math
import secrets
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from exoplore.atomic import atomic_write

SCALARS_DIR = Path("logs") / "scalars"  # TorchRL CSVLogger: <run dir>/logs/scalars/<metric>.csv
WANDB_DIR = "wandb"
WANDB_ID_FILE = "exoplore_run_id"  # under <run dir>/wandb/: one wandb run id per run dir


class Tracker:
    def __init__(
        self,
        logger_cfg: Any,  # the logger group: a LoggerConfig, a DictConfig or a mapping
        run_dir: str | Path,
        config: DictConfig | Mapping[str, Any] | None = None,
        run_name: str = "run",
        group: str | None = None,
        job_type: str | None = None,
        resume_step: int | None = None,
    ) -> None:
        cfg = OmegaConf.create(logger_cfg) if not isinstance(logger_cfg, DictConfig) else logger_cfg
        self.backend = cfg.backend
        self.log_every = int(cfg.get("log_every", 1))
        self.run_dir = Path(run_dir)
        self._logger = None
        if self.backend == "csv":
            from torchrl.record.loggers import CSVLogger

            self._logger = CSVLogger(exp_name="logs", log_dir=str(self.run_dir))
            # TorchRL puts files under <log_dir>/<exp_name>/scalars/<metric>.csv.
        elif self.backend == "wandb":
            from torchrl.record.loggers import WandbLogger

            wb = cfg.wandb
            self._logger = WandbLogger(
                exp_name=run_name,
                offline=wb.mode == "offline",
                save_dir=str(self.run_dir),
                project=wb.project,
                entity=wb.get("entity"),
                group=wb.get("group") or group,
                job_type=job_type or wb.get("job_type", "train"),
                tags=list(wb.get("tags", [])),
                mode=wb.mode,
                log_env_packages=False,
                **wandb_resume_kwargs(self.run_dir, resume_step),
            )
        elif self.backend != "none":
            raise ValueError(
                f"logger.backend={self.backend!r} is not allowed; allowed: 'csv', 'wandb', 'none'"
            )
        if config is not None and self._logger is not None:
            self._logger.log_hparams(OmegaConf.create(config) if isinstance(config, Mapping) else config)

    def log(self, metrics: Mapping[str, float], step: int) -> None:
        """Log scalar metrics at ``step`` (every ``log_every``-th step)."""
        if self._logger is None or step % self.log_every:
            return
        finite = {name: float(v) for name, v in metrics.items() if math.isfinite(float(v))}
        if self.backend == "wandb":  # one history row per step, so a resume can rewind to a step
            self._logger.experiment.log(finite, step=step)
            return
        for name, value in finite.items():
            self._logger.log_scalar(name, value, step=step)

    def close(self) -> None:
        if self.backend == "wandb" and self._logger is not None:
            self._logger.experiment.finish()
        self._logger = None

    def __enter__(self) -> Tracker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def wandb_resume_kwargs(run_dir: Path, resume_step: int | None) -> dict[str, Any]:
    """``wandb.init`` arguments that keep one run per run dir: its stored id, rewound to
    ``resume_step`` when an earlier attempt of this run dir logged to it."""
    id_file = run_dir / WANDB_DIR / WANDB_ID_FILE
    if id_file.is_file():
        run_id = id_file.read_text().strip()
        if resume_step is not None:
            return {"id": run_id, "resume": None, "resume_from": f"{run_id}?_step={int(resume_step)}"}
        return {"id": run_id}
    run_id = secrets.token_hex(4)
    atomic_write(id_file, lambda f: f.write(run_id.encode()))
    return {"id": run_id}


def truncate_scalar_logs(run_dir: str | Path, step: int) -> list[Path]:
    """Cut every CSV scalar log of ``run_dir`` to one row per step <= ``step``; returns the files changed.

    Why: a run killed after its last checkpoint logged steps that its resumed run logs again.
    Each file is rewritten atomically, keeping per step its last row (the attempt that continued;
    logs of older versions could hold a step twice), in step order; a torn last line is dropped.
    """
    changed = []
    for path in sorted((Path(run_dir) / SCALARS_DIR).rglob("*.csv")):
        text = path.read_text()
        kept = kept_rows(text, step)
        if kept != text:
            atomic_write(path, lambda f, data=kept: f.write(data.encode()))
            changed.append(path)
    return changed


def kept_rows(text: str, step: int) -> str:
    """The ``step,value`` lines of ``text`` kept by :func:`truncate_scalar_logs`."""
    rows: dict[int, str] = {}
    for line in text.splitlines():
        row_step = parse_row(line)
        if row_step is not None and row_step <= step:
            rows[row_step] = line
    return "".join(f"{rows[s]}\n" for s in sorted(rows))


def parse_row(line: str) -> int | None:
    """The step of a well-formed ``step,value`` line, else None (a line torn by a kill)."""
    parts = line.split(",")
    if len(parts) != 2:
        return None
    try:
        float(parts[1])
        return int(parts[0])
    except ValueError:
        return None


def sweep_group() -> str | None:
    """The sweep this Hydra job belongs to (its sweep dir name), or None for a single run."""
    try:
        from hydra.core.hydra_config import HydraConfig

        hc = HydraConfig.get()
    except (ImportError, ValueError):
        return None
    if hc.mode is None or hc.mode.name != "MULTIRUN":
        return None
    return Path(hc.sweep.dir).name
