"""Hydra's own launchers (joblib, submitit SLURM) with one change: a failing job never takes the sweep down.

Why: the apps turn a bad config into ``SystemExit`` (one clear line, no traceback). Hydra's
``run_job`` only records ``Exception`` as a failed job, so a ``SystemExit`` escapes it; under
the joblib launcher that aborts ``joblib.Parallel``, which kills the sibling jobs mid-run.
:class:`ContainedTask` wraps the app's task function so that every failure is an ordinary
exception (Hydra then marks the job FAILED and runs the rest) and leaves ``job_status.json``
in the job directory, which ``report.py`` reads.

Sweep exit code: Hydra's sweeper raises the first failed job's error after the whole batch has
finished, so ``python app.py -m ...`` exits 1 when any job failed and 0 when all succeeded.
The launcher classes themselves live in ``hydra_plugins/exoplore_launchers`` (Hydra only
instantiates launchers from the ``hydra_plugins`` namespace); select them with
``hydra/launcher=local`` (joblib) or ``hydra/launcher=slurm`` (submitit).
"""

from __future__ import annotations

import json
import time
import traceback
from pathlib import Path
from typing import Any

JOB_STATUS_FILE = "job_status.json"


class JobFailed(RuntimeError):
    """An app stopped with ``SystemExit`` (non-zero) inside a sweep job."""


def _output_dir() -> Path | None:
    from hydra.core.hydra_config import HydraConfig

    try:
        return Path(HydraConfig.get().runtime.output_dir)
    except ValueError:  # not inside a Hydra job
        return None


def write_job_status(
    status: str, started: float, error: str | None = None, detail: str | None = None
) -> None:
    out = _output_dir()
    if out is None:
        return
    out.mkdir(parents=True, exist_ok=True)
    doc = {"status": status, "wall_s": round(time.time() - started, 3), "error": error, "traceback": detail}
    (out / JOB_STATUS_FILE).write_text(json.dumps(doc, indent=1))


class ContainedTask:
    """Callable wrapper of a Hydra task function (picklable: a module-level class)."""

    def __init__(self, task_function: Any) -> None:
        self.task_function = task_function

    def __call__(self, cfg: Any) -> Any:
        started = time.time()
        try:
            result = self.task_function(cfg)
        except KeyboardInterrupt:
            write_job_status("interrupted", started, "KeyboardInterrupt")
            raise
        except SystemExit as err:
            if err.code in (None, 0):
                write_job_status("ok", started)
                return None
            write_job_status("failed", started, str(err.code))
            raise JobFailed(str(err.code)) from None
        except Exception as err:
            write_job_status("failed", started, f"{type(err).__name__}: {err}", traceback.format_exc())
            raise
        write_job_status("ok", started)
        return result
