"""``pws.py``: evalPWS (Alg. 2) of a generator, or Alg. 1 (MEE selection) over a training multirun.

``generator=PATH``: evalPWS over ``grid`` (stride x cadence ratios, exo at ``kappa``/``delay``,
0 by default) -> ``pws_points.csv`` (every grid point with its status), ``pws.json`` and
``pws_curve.png``/``.csv`` (speed-CoT with the human reference). ``select=MULTIRUN_DIR`` (one
generator per job): evalPWS of every job that has ``generator.pt`` but no ``pws.json`` (or all
with ``recompute``), written into the job directory, then ``select_mee_params`` +
``write_selection`` into the run dir.

Every input is checked first (:func:`check_pws`: config, grid, each generator and its training
ranges, exoplore/rollout/ranges.py); the warnings of an allowed extrapolation go into pws.json.
The simulation groups: exoplore/apps/generator.py.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf

from exoplore.analysis.pws import (
    PWS_FILE,
    eval_pws,
    lower_envelope_index,
    select_mee_params,
    write_pws_json,
    write_selection,
)
from exoplore.analysis.references import PWS_HUMAN
from exoplore.apps.cli import fail
from exoplore.apps.common import run_dir, track
from exoplore.apps.generator import (
    GENERATOR_FILE,
    EvalPlan,
    GeneratorSimConfig,
    RolloutOptionsConfig,
    check_gait_inputs,
    load_checked_generator,
    record_simulation,
    simulation_config,
    validate_eval,
)
from exoplore.config import ConfigError, check
from exoplore.constants import EXO_KEYS, GAIT_KEYS, SEVERITY
from exoplore.tables import write_rows

if TYPE_CHECKING:
    from exoplore.rollout.runner import RolloutResult

log = logging.getLogger(__name__)


@dataclass
class PWSGridConfig:
    """The (L, f) grid of evalPWS as env ratios: lists (``{start, stop, num}`` also accepted), e.g.
    ``'grid.stride_ratio=[0.8,1.0]'``; L = 0.67 m x stride ratio, f = 1.82 steps/s x cadence ratio."""

    stride_ratio: Any = field(default_factory=lambda: [0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3])
    cadence_ratio: Any = field(default_factory=lambda: [0.75, 0.83, 0.91, 0.99, 1.07, 1.15, 1.23, 1.31])


@dataclass
class PWSAppConfig(GeneratorSimConfig):
    """Root of ``conf/pws.yaml``: evalPWS (Alg. 2) of one generator, or Alg. 1 over a multirun."""

    generator: str | None = None  # exported generator to evaluate
    select: str | None = None  # a training multirun dir: evalPWS per job, then pick (alpha, beta)
    recompute: bool = False  # select mode: redo jobs that already have a pws.json
    write_beside_generator: bool = False  # also write pws.json next to the generator
    grid: PWSGridConfig = field(default_factory=PWSGridConfig)
    kappa: float = 0.0  # Alg. 2 runs without assistance
    delay: float = 0.0
    severity: float | None = None
    allow_extrapolation: bool = False  # grid or exo outside the generator's training ranges: warn, not fail
    method: str = "argmin"  # argmin (paper) | quadratic | ralston
    bin_width: float | None = 0.05  # m/s bins of the lower envelope
    speed_from: str = "commanded"  # commanded (L, f of the grid, paper) | measured (from the cycles)
    v_real: float = PWS_HUMAN  # m/s, the human PWS (docs/method.md sec. 15)
    rollout: RolloutOptionsConfig = field(default_factory=RolloutOptionsConfig)
    # start phases per grid point, e.g. [0, 0.25, 0.5, 0.75]: each point is rolled out from each,
    # its CoT is the mean over the valid ones (a point needs half of them valid); single rollouts
    # move by ~0.5% from trajectory chaos, which can decide a flat curve's argmin. []: rollout.phase0
    phases: list[float] = field(default_factory=list)
    figures: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        check(
            all(0.0 <= p < 1.0 for p in self.phases),
            "phases",
            self.phases,
            "start phases in [0, 1), or [] for rollout.phase0 alone",
        )
        check(
            (self.generator is None) != (self.select is None),
            "generator/select",
            (self.generator, self.select),
            "exactly one of generator=PATH or select=MULTIRUN_DIR",
        )
        check(
            self.method in ("argmin", "quadratic", "ralston"),
            "method",
            self.method,
            "'argmin', 'quadratic' or 'ralston'",
        )
        check(self.bin_width is None or self.bin_width > 0, "bin_width", self.bin_width, "> 0 m/s or null")
        check(
            self.speed_from in ("commanded", "measured"),
            "speed_from",
            self.speed_from,
            "'commanded' or 'measured'",
        )
        check(math.isfinite(self.v_real) and self.v_real > 0, "v_real", self.v_real, "> 0 m/s")
        check(self.kappa >= 0, "kappa", self.kappa, ">= 0 N m")


def grid_axis(spec: Any, name: str) -> np.ndarray:
    """A grid axis from a list of ratios or ``{start, stop, num}`` (inclusive linspace)."""
    spec = OmegaConf.to_container(spec, resolve=True) if OmegaConf.is_config(spec) else spec
    if isinstance(spec, dict):
        missing = sorted({"start", "stop", "num"} - set(spec))
        if missing or set(spec) - {"start", "stop", "num"}:
            raise ValueError(f"grid.{name}={spec!r} is not allowed; allowed: a list or {{start, stop, num}}")
        values = np.linspace(float(spec["start"]), float(spec["stop"]), int(spec["num"]))
    else:
        values = np.atleast_1d(np.asarray(spec, dtype=float))
    if values.ndim != 1 or not values.size or not np.all(np.isfinite(values) & (values > 0)):
        raise ValueError(f"grid.{name}={spec!r} is not allowed; allowed: one or more ratios > 0")
    return values


def pws_samples(cfg: DictConfig) -> list[dict]:
    """The stride x cadence grid as rollout samples (stride-major)."""
    strides = grid_axis(cfg.grid.stride_ratio, "stride_ratio")
    cadences = grid_axis(cfg.grid.cadence_ratio, "cadence_ratio")
    return [
        {
            "stride_ratio": float(s),
            "cadence_ratio": float(c),
            "kappa": float(cfg.kappa),
            "delay": float(cfg.delay),
            "severity": cfg.severity,
        }
        for s in strides
        for c in cadences
    ]


def grid_inputs(cfg: DictConfig) -> list[tuple[str, str, Any]]:
    """The (input, key, value) triples of the evalPWS grid and its exo setting."""
    axes = [(key, f"grid.{key}", float(v)) for key in GAIT_KEYS for v in grid_axis(cfg.grid[key], key)]
    exo = [(k, k, cfg[k]) for k in (*EXO_KEYS, SEVERITY)]
    return [*axes, *exo]


def write_speed_measures(
    result: RolloutResult, png: Path, bin_width: float | None, show_cot_human: bool = True
) -> Path:
    """CoT, step length and cadence against the *measured* speed of every valid grid point, and of
    the lowest-CoT point per speed bin (the gait the CoT would choose), with the human references
    (Ralston's CoT only where the CoT is in joules; Whittington & Thelen's three points)."""
    from exoplore.analysis.figures import plot_speed_measures
    from exoplore.rollout.cycles import measure_columns

    cols = measure_columns(result.measures)
    keys = ("speed", "cot_per_kg", "step_length", "cadence_hz")
    grid = {k: np.asarray(cols[k], dtype=float) for k in keys}
    best = lower_envelope_index(grid["speed"], grid["cot_per_kg"], bin_width)
    conditions = {"grid points": grid, "lowest CoT per speed bin": {k: v[best] for k, v in grid.items()}}
    files = plot_speed_measures(conditions, png, variables=keys[1:] if show_cot_human else keys[2:])
    return files["png"]


class PWSFailed(RuntimeError):
    """No grid point gave a valid rollout, so there is no PWS."""


def grid_gait(cfg: DictConfig, runs: list[RolloutResult]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(L, f, CoT) of every grid point over the runs of its start phases: the commanded or the
    measured gait (``speed_from``, measured: the mean over the valid runs) and the mean CoT of the
    valid runs; a point with fewer than half of its runs valid has CoT NaN and (L, f) = 1, which
    the CoT ignores."""
    from exoplore.rollout.runner import commanded_gait

    def per_run(attr: str) -> np.ndarray:
        return np.array([[getattr(m, attr) if m.valid else np.nan for m in r.measures] for r in runs])

    cot_runs = per_run("cot_per_kg")
    n_valid = np.isfinite(cot_runs).sum(axis=0)
    enough = 2 * n_valid >= len(runs)
    with np.errstate(invalid="ignore"):  # a point with no valid run: NaN, dropped below
        cot = np.where(enough, np.nanmean(np.where(n_valid > 0, cot_runs, 0.0), axis=0), np.nan)
        if cfg.speed_from == "measured":
            L, f = (
                np.nanmean(np.where(n_valid > 0, per_run(a), 1.0), axis=0)
                for a in ("step_length", "cadence_hz")
            )
        else:
            L, f = commanded_gait(runs[0].samples)
    L, f = np.where(np.isfinite(cot), L, 1.0), np.where(np.isfinite(cot), f, 1.0)
    return L, f, cot


def _pooled(runs: list[RolloutResult]) -> RolloutResult:
    """The runs of every start phase as one result (for the tables and the speed figure)."""
    from exoplore.rollout.runner import RolloutResult

    if len(runs) == 1:
        return runs[0]
    samples = {k: np.concatenate([r.samples[k] for r in runs]) for k in runs[0].samples}
    trajectories = [t for r in runs for t in r.trajectories]
    measures = [m for r in runs for m in r.measures]
    return RolloutResult(
        samples=samples, trajectories=trajectories, measures=measures, options=runs[0].options
    )


def eval_generator_pws(
    cfg: DictConfig,
    generator_path: str | Path,
    out_dir: str | Path,
    rollout_fn: Callable[..., RolloutResult] | None = None,
    progress: bool = True,
    warnings: list[str] | None = None,
):
    """evalPWS of one generator into ``out_dir`` (pws_points.csv, pws.json, figure); returns the
    :class:`~exoplore.analysis.PWSResult` or raises :class:`PWSFailed` (points still written).
    ``rollout_fn`` replaces :func:`~exoplore.rollout.runner.rollout`; ``warnings``: those of
    allowed extrapolation (:func:`check_pws`), kept in pws.json."""
    from exoplore.mee.base import cot_unit
    from exoplore.rollout.cycles import summarize
    from exoplore.rollout.runner import RolloutOptions, measures_rows, rollout

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    generator = load_checked_generator(generator_path)
    sim = simulation_config(cfg, generator)
    options = RolloutOptions.from_config(cfg.rollout)
    phases = [float(p) for p in cfg.phases] or [options.phase0]
    run_phase = rollout_fn or rollout
    runs = [
        run_phase(
            generator,
            sim,
            pws_samples(cfg),
            options=dataclasses.replace(options, phase0=p),
            progress=progress,
        )
        for p in phases
    ]
    result = _pooled(runs)
    mee = OmegaConf.to_container(sim.get("mee"), resolve=True)
    unit = cot_unit(mee["name"])
    rows = [
        {**row, "phase0": p} for p, run in zip(phases, runs, strict=True) for row in measures_rows(run, unit)
    ]
    write_rows(out / "pws_points.csv", rows)
    L, f, cot = grid_gait(cfg, runs)
    counts = summarize(result.measures)
    if not np.isfinite(cot).any():
        raise PWSFailed(
            f"evalPWS of {generator_path}: none of the {len(rows)} grid rollouts is valid "
            f"({counts['n_fell']} fell, {counts['n_too_few_cycles']} too few cycles, "
            f"{counts['n_no_progress']} no progress); points in {out / 'pws_points.csv'}"
        )
    pws = eval_pws(L, f, cot, method=cfg.method, bin_width=cfg.bin_width)
    meta = {
        "generator": str(generator_path),
        "speed_from": cfg.speed_from,
        "kappa": float(cfg.kappa),
        "delay": float(cfg.delay),
        "counts": counts,
        "rollout": OmegaConf.to_container(cfg.rollout),
        "phases": phases,
        "mee": mee,
        "warnings": list(warnings or []),
    }
    write_pws_json(out, pws, cot_unit=unit, meta=meta)
    if cfg.figures:
        write_pws_figures(cfg, result, pws, unit, out)
    log.info(
        "PWS %.3f m/s (CoT %.3f %s) from %d valid of %d points -> %s",
        pws.pws,
        pws.cot_min,
        unit,
        int(np.isfinite(cot).sum()),
        cot.size,
        out,
    )
    return pws


def write_pws_figures(cfg: DictConfig, result: RolloutResult, pws, unit: str, out: Path) -> None:
    """The speed-CoT curve and the speed measures; the human curves only where the CoT is in joules."""
    from exoplore.analysis.figures import plot_pws_curves

    joules = unit == "J/kg/m"
    plot_pws_curves(
        {"simulation": pws}, out / "pws_curve.png", show_human=joules, ylabel=f"CoT ({unit})", cot_unit=unit
    )
    write_speed_measures(result, out / "speed_measures.png", cfg.bin_width, show_cot_human=joules)


def _job_dirs(root: Path) -> list[Path]:
    """Hydra job directories (parents of ``.hydra/config.yaml``) under ``root``."""
    return sorted(p.parent.parent for p in root.rglob(".hydra/config.yaml"))


def _pending_generators(cfg: DictConfig) -> list[Path]:
    """select mode: the generators of the jobs to evaluate (no pws.json yet, or all with recompute)."""
    root = Path(cfg.select)
    check(root.is_dir(), "select", cfg.select, "a training multirun directory")
    jobs = _job_dirs(root)
    check(bool(jobs), "select", cfg.select, "a multirun directory with Hydra jobs (<job>/.hydra/config.yaml)")
    pending = []
    for job in jobs:
        if (job / PWS_FILE).is_file() and not cfg.recompute:
            continue
        if not (job / GENERATOR_FILE).is_file():
            log.warning("%s: no %s; it is listed as missing in the selection", job, GENERATOR_FILE)
            continue
        pending.append(job / GENERATOR_FILE)
    return pending


def check_pws(cfg: DictConfig) -> EvalPlan:
    """Every input of pws.py before any rollout: config, grid, each generator and its ranges."""
    validate_eval(cfg)
    inputs = grid_inputs(cfg)
    paths = [Path(cfg.generator)] if cfg.generator is not None else _pending_generators(cfg)
    key = "generator" if cfg.generator is not None else "select"
    warnings, sims = {}, []
    for path in paths:
        generator = load_checked_generator(path, key)
        try:
            sims.append(simulation_config(cfg, generator))
            warnings[str(path)] = check_gait_inputs(cfg, generator, sims[-1], inputs)
        except ConfigError as err:
            raise ConfigError(f"{err} (generator {path})" if key == "select" else str(err)) from None
    return EvalPlan(samples=pws_samples(cfg), warnings=warnings, sims=sims)


def run_pws(
    cfg: DictConfig,
    out_dir: str | Path,
    rollout_fn: Callable[..., RolloutResult] | None = None,
    progress: bool = True,
    plan: EvalPlan | None = None,
) -> dict[str, Any]:
    """The work of ``pws.py`` (module docstring): one generator, or the selection over a multirun."""
    plan = plan or check_pws(cfg)
    record_simulation(cfg, plan.sims)  # .hydra/config.yaml: the groups simulated, not the defaults
    if cfg.generator is not None:
        return _pws_of_generator(cfg, Path(out_dir), rollout_fn, progress, plan)
    return _select(cfg, Path(out_dir), rollout_fn, progress, plan)


def _pws_of_generator(cfg: DictConfig, out: Path, rollout_fn, progress: bool, plan: EvalPlan) -> dict:
    """``generator=PATH``: evalPWS into ``out`` (and beside the generator with write_beside_generator)."""
    try:
        pws = eval_generator_pws(
            cfg, cfg.generator, out, rollout_fn, progress, plan.warnings[str(cfg.generator)]
        )
    except PWSFailed as err:
        fail(str(err))
    if cfg.write_beside_generator:
        write_pws_json(Path(cfg.generator).parent, pws, meta={"generator": str(cfg.generator)})
    track(cfg, out, "pws", {"pws": pws.pws, "cot_min": pws.cot_min, "n_invalid": pws.n_invalid})
    return {"pws": pws.pws, "cot_min": pws.cot_min, "out_dir": str(out)}


def _select(cfg: DictConfig, out: Path, rollout_fn, progress: bool, plan: EvalPlan) -> dict:
    """``select=MULTIRUN_DIR``: evalPWS into each pending job dir, then Alg. 1 into ``out``."""
    evaluated = []
    for path, warnings in plan.warnings.items():
        job = Path(path).parent
        try:
            eval_generator_pws(cfg, path, job, rollout_fn, progress, warnings)
            evaluated.append({"job_dir": str(job), "status": "ok"})
        except PWSFailed as err:
            (job / PWS_FILE).unlink(missing_ok=True)  # a stale result must not stand in for this one
            log.error("%s", err)
            evaluated.append({"job_dir": str(job), "status": str(err)})
    try:
        selection = select_mee_params(Path(cfg.select), v_real=cfg.v_real)
    except ValueError as err:
        fail(f"pws select: {err}")
    files = write_selection(selection, out)
    summary = {
        "alpha": selection.alpha,
        "beta": selection.beta,
        "pws": selection.pws,
        "error": selection.error,
        "v_real": selection.v_real,
        "evaluated": evaluated,
        "jobs": selection.jobs,
        "files": {k: str(v) for k, v in files.items()},
    }
    (out / "selection.json").write_text(json.dumps(summary, indent=1, default=str))
    track(
        cfg,
        out,
        "mee_selection",
        {
            "alpha": selection.alpha,
            "beta": selection.beta,
            "pws": selection.pws,
            "abs_error": selection.error,
        },
    )
    log.info(
        "selected (alpha, beta) = (%s, %s): PWS %.3f m/s, |error| %.3f",
        selection.alpha,
        selection.beta,
        selection.pws,
        selection.error,
    )
    return summary


def work(cfg: DictConfig, plan: EvalPlan) -> dict[str, Any]:
    """The ``pws.py`` task's work on :func:`check_pws`'s plan: evalPWS (or the selection) into the
    Hydra run dir."""
    return run_pws(cfg, run_dir(), plan=plan)


ConfigStore.instance().store(name="pws_schema", node=PWSAppConfig)
