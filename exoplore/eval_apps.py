"""Library side of ``rollout.py`` and ``pws.py`` (the thin Hydra apps at the repo root).

``run_rollout(cfg, out_dir)``: roll the generator out on ``samples`` (or the single
``stride, cadence, kappa, delay, severity``) and write into ``out_dir``:
``trajectories/sample_<i>.npz|.json`` (the trajectory format), ``measures.csv`` (one row per
sample), ``summary.json`` (valid / fell counts), figures of the kept cycles of each valid
sample (``kinematics_<i>.png`` joint angles in degrees, ``activations_<i>.png`` heat map, each
with its CSV) and, with ``video.enabled``, ``video_<i>.mp4|gif``.

``run_pws(cfg, out_dir)``: evalPWS (Alg. 2) over ``grid`` (stride x cadence ratios, exo at
``kappa``/``delay``, 0 by default) -> ``pws_points.csv`` (every grid point with its status),
``pws.json`` and ``pws_curve.png``/``.csv`` (speed-CoT with the human reference). With
``select=MULTIRUN_DIR`` (a training multirun, one generator per job): evalPWS of every job
that has ``generator.pt`` but no ``pws.json`` (or all with ``recompute``), written into the job
directory, then Alg. 1 (``select_mee_params`` + ``write_selection``) into ``out_dir``.

Both check every input first (``check_rollout``, ``check_pws``: config, generator files, samples
or grid against the generator's training ranges, exoplore/ranges.py); the warnings of an allowed
extrapolation go into summary.json / pws.json.

Simulation groups: with ``config_from_generator`` (default) the env/model/exo/reward/mee/
pathology/mcn groups come from the config the trainer stored in the generator
(``meta["config"]``), so the rollout matches training; ``env.num_envs`` and
``env.physics_threads`` always come from this app's config (they are machine settings), and so
do the groups listed in ``groups_from_app`` (``mee``, ``reward``: what is measured, not what the
policy sees).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from exoplore.config import ConfigError, check
from exoplore.eval_config import SIM_GROUPS, validate_eval  # also stores rollout_schema, pws_schema
from exoplore.mee.base import cot_unit
from exoplore.rollout.runner import (
    SAMPLE_KEYS,
    RolloutOptions,
    RolloutResult,
    commanded_gait,
    measures_rows,
    normalize_samples,
    rollout,
)
from exoplore.tables import write_rows

log = logging.getLogger(__name__)

GENERATOR_FILE = "generator.pt"  # what exoplore.learn.trainer exports into its run dir
MACHINE_ENV_KEYS = ("num_envs", "physics_threads")


def simulation_config(cfg: DictConfig, generator) -> DictConfig:
    """The config to build the env from: this app's groups, or the generator's stored ones."""
    sim = OmegaConf.create({k: OmegaConf.to_container(cfg[k], resolve=True) for k in SIM_GROUPS if k in cfg})
    sim.seed = int(cfg.seed)
    stored = generator.meta.get("config") if isinstance(getattr(generator, "meta", None), dict) else None
    if cfg.get("config_from_generator", True) and stored:
        trained = OmegaConf.create(stored) if isinstance(stored, str) else OmegaConf.create(dict(stored))
        for group in SIM_GROUPS:
            if group in trained and group not in cfg.get("groups_from_app", ()):
                sim[group] = OmegaConf.to_container(trained[group], resolve=True)
        for key in MACHINE_ENV_KEYS:
            sim.env[key] = cfg.env[key]
    elif cfg.get("config_from_generator", True):
        log.warning("the generator stores no training config; simulating with this app's groups")
    return sim


def _track(cfg: DictConfig, out: Path, job_type: str, metrics: dict[str, float]) -> None:
    """Log the app's result once (step 0) to the configured tracker (``logger`` group)."""
    from exoplore.tracking import Tracker, sweep_group

    with Tracker(cfg.logger, out, config=cfg, run_name=job_type, group=sweep_group(),
                 job_type=job_type) as tr:
        tr.log({f"{job_type}/{k}": v for k, v in metrics.items()}, step=0)


def _samples(cfg: DictConfig) -> list[dict]:
    if cfg.get("samples"):
        return [dict(s) for s in OmegaConf.to_container(cfg.samples, resolve=True)]
    return [{"stride": cfg.stride, "cadence": cfg.cadence, "kappa": cfg.kappa, "delay": cfg.delay,
             "severity": cfg.severity}]


VALIDATED_JOINTS = ("hip_flexion", "knee_angle", "ankle_angle")  # the paper's validation (R 0.89-0.97)


def validation_rows(sim: dict[str, np.ndarray], reference) -> list[dict]:
    """NRMSE / Pearson R / NDTW of the mean simulated cycle against the reference, per joint of
    :data:`VALIDATED_JOINTS` (both sides); angles in rad."""
    from exoplore.analysis.metrics import compare

    rows = []
    for joint in VALIDATED_JOINTS:
        for side in ("r", "l"):
            name = f"{joint}_{side}"
            if name in sim and name in reference.mean:
                mean = np.atleast_2d(sim[name]).mean(axis=0)
                rows.append({"joint": name, **compare(mean, reference.mean[name])})
    return rows


def write_cycle_figures(result: RolloutResult, i: int, out_dir: Path) -> tuple[dict[str, Path], list[dict]]:
    """Joint-angle curves (deg) against the built-in human reference with their NRMSE / R / NDTW
    (``validation_<i>.csv``), the vertical GRF and the activation heat map over the kept cycles;
    returns the files and the validation rows."""
    from exoplore.analysis.figures import plot_activation_heatmap, plot_cycle_curves
    from exoplore.analysis.references import builtin_cycle_reference
    from exoplore.rollout.cycles import cycle_profiles

    traj = result.trajectories[i]
    options = result.options.cycle_options()
    prof = cycle_profiles(traj, options)
    files = {}
    joints = prof.curves["joint_angles"]
    sim = {name: joints[..., k] for k, name in enumerate(traj.joint_names)}
    reference = builtin_cycle_reference(traj.joint_names, options.n_points)
    leg = [n for n in traj.joint_names if n.endswith("_r") and not n.startswith(("arm", "elbow"))]
    files["kinematics"] = plot_cycle_curves(sim, out_dir / f"kinematics_{i}.png", reference=reference,
                                            variables=leg or None, ylabel="angle (deg)",
                                            scale=180.0 / np.pi)["png"]
    rows = validation_rows(sim, reference)
    files["validation"] = write_rows(out_dir / f"validation_{i}.csv", rows)
    if "grf" in prof.curves:  # [C, n, 3, 2] body weights; the vertical axis of both feet
        grf = prof.curves["grf"]
        vertical = {"vertical GRF right": grf[..., 2, 0], "vertical GRF left": grf[..., 2, 1]}
        files["grf"] = plot_cycle_curves(vertical, out_dir / f"grf_{i}.png", ylabel="body weights")["png"]
    files["activations"] = plot_activation_heatmap(prof.curves["activations"], traj.muscle_names,
                                                   out_dir / f"activations_{i}.png")["png"]
    return files, rows


@dataclass
class EvalPlan:
    """What the checks of rollout.py / pws.py found: the loaded generator(s), the simulation, the
    samples and the warnings of allowed extrapolation (written into the app's outputs)."""

    generator: Any = None
    sim: DictConfig | None = None
    samples: list[dict] = field(default_factory=list)
    warnings: dict[str, list[str]] = field(default_factory=dict)  # generator path -> warnings


def load_checked_generator(path: str | Path, key: str = "generator") -> Any:
    """The generator at ``path``; a file that is not one is a ConfigError naming ``key``."""
    from exoplore.learn.export import load_generator

    try:
        return load_generator(path)
    except ValueError as err:
        text = str(err).removeprefix(str(path)).lstrip()  # the message starts with the path
        raise ConfigError(f"{key}={str(path)!r} {text}") from None


def check_gait_inputs(cfg: DictConfig, generator: Any, sim: DictConfig,
                      inputs: list[tuple[str, str, Any]]) -> list[str]:
    """``(input, key, value)`` against the generator's training ranges and the limits of ``sim``
    (exoplore/ranges.py); returns the warnings of allowed extrapolation."""
    from exoplore.ranges import check_inputs, generator_ranges

    trained, hard = generator_ranges(generator, sim)
    return check_inputs(inputs, trained, hard, bool(cfg.get("allow_extrapolation", False)))


def sample_inputs(cfg: DictConfig, samples: list[dict]) -> list[tuple[str, str, Any]]:
    """The (input, key, value) triples of rollout samples: ``kappa`` or ``samples[i].kappa``."""
    columns = normalize_samples(samples)  # ValueError naming the sample for a bad or missing value
    prefix = (lambda i: f"samples[{i}].") if cfg.get("samples") else (lambda i: "")
    return [(k, f"{prefix(i)}{k}", float(columns[k][i])) for i in range(len(samples)) for k in SAMPLE_KEYS]


def check_rollout(cfg: DictConfig) -> EvalPlan:
    """Every input of rollout.py before any rollout: config, generator file, samples and ranges."""
    validate_eval(cfg)
    samples = _samples(cfg)
    video = cfg.video
    check(not video.enabled or video.sample < len(samples), "video.sample", video.sample,
          f"a sample index in [0, {len(samples)})")
    generator = load_checked_generator(cfg.generator)
    sim = simulation_config(cfg, generator)
    warnings = check_gait_inputs(cfg, generator, sim, sample_inputs(cfg, samples))
    return EvalPlan(generator, sim, samples, {str(cfg.generator): warnings})


def run_rollout(cfg: DictConfig, out_dir: str | Path, progress: bool = True,
                plan: EvalPlan | None = None) -> dict[str, Any]:
    """The ``rollout.py`` app (module docstring); returns the summary written to summary.json."""
    from exoplore.rollout.cycles import summarize
    from exoplore.rollout.trajectory import save_trajectory

    plan = plan or check_rollout(cfg)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    video = cfg.video
    result = rollout(plan.generator, plan.sim, plan.samples,
                     options=RolloutOptions.from_config(cfg.rollout), progress=progress,
                     record_qpos=[video.sample] if video.enabled else ())
    for i, traj in enumerate(result.trajectories):
        save_trajectory(traj, out / "trajectories" / f"sample_{i}")
    write_rows(out / "measures.csv", measures_rows(result))
    summary = {**summarize(result.measures), "generator": str(cfg.generator),
               "warnings": plan.warnings[str(cfg.generator)], "files": {}, "validation": {}}
    if cfg.figures:
        for i, m in enumerate(result.measures):
            if m.valid:
                files, rows = write_cycle_figures(result, i, out)
                summary["files"][f"sample_{i}"] = {k: str(p) for k, p in files.items()}
                summary["validation"][f"sample_{i}"] = rows
    if video.enabled:
        from exoplore.analysis.video import render_rollout

        i = int(video.sample)
        path = render_rollout(result.model, result.qpos[i], result.trajectories[i].time,
                              out / f"video_{i}.{video.format}", fps=video.fps, width=video.width,
                              height=video.height, max_seconds=video.max_seconds, distance=video.distance,
                              azimuth=video.azimuth, elevation=video.elevation)
        summary["files"]["video"] = str(path)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    _track(cfg, out, "rollout", {k: summary[k] for k in ("n_samples", "n_valid", "n_fell")})
    log.info("%d samples: %d valid, %d fell -> %s", summary["n_samples"], summary["n_valid"],
             summary["n_fell"], out)
    return summary


# ---------------------------------------------------------------------------------------- evalPWS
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
    return [{"stride": float(s), "cadence": float(c), "kappa": float(cfg.kappa), "delay": float(cfg.delay),
             "severity": cfg.severity} for s in strides for c in cadences]


def grid_inputs(cfg: DictConfig) -> list[tuple[str, str, Any]]:
    """The (input, key, value) triples of the evalPWS grid and its exo setting."""
    axes = [(name, f"grid.{key}", float(v))
            for name, key in (("stride", "stride_ratio"), ("cadence", "cadence_ratio"))
            for v in grid_axis(cfg.grid[key], key)]
    exo = [(k, k, cfg[k]) for k in ("kappa", "delay", "severity")]
    return [*axes, *exo]


def write_speed_measures(result: RolloutResult, png: Path, bin_width: float | None,
                         show_cot_human: bool = True) -> Path:
    """CoT, step length and cadence against the *measured* speed of every valid grid point, and of
    the lowest-CoT point per speed bin (the gait the CoT would choose), with the human references
    (Ralston's CoT only where the CoT is in joules; Whittington & Thelen's three points)."""
    from exoplore.analysis.figures import plot_speed_measures
    from exoplore.analysis.pws import lower_envelope_index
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


def eval_generator_pws(cfg: DictConfig, generator_path: str | Path, out_dir: str | Path,
                       rollout_fn: Callable[..., RolloutResult] = rollout, progress: bool = True,
                       warnings: list[str] | None = None):
    """evalPWS of one generator into ``out_dir`` (pws_points.csv, pws.json, figure); returns the
    :class:`~exoplore.analysis.PWSResult` or raises :class:`PWSFailed` (points still written).
    ``warnings``: those of allowed extrapolation (:func:`check_pws`), kept in pws.json."""
    from exoplore.analysis.pws import eval_pws, write_pws_json
    from exoplore.rollout.cycles import summarize

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    generator = load_checked_generator(generator_path)
    sim = simulation_config(cfg, generator)
    result = rollout_fn(generator, sim, pws_samples(cfg),
                        options=RolloutOptions.from_config(cfg.rollout), progress=progress)
    rows = measures_rows(result)
    write_rows(out / "pws_points.csv", rows)
    if cfg.speed_from == "measured":
        L = np.array([m.step_length if m.valid else np.nan for m in result.measures])
        f = np.array([m.cadence_hz if m.valid else np.nan for m in result.measures])
    else:
        L, f = commanded_gait(result.samples)
    cot = np.array([m.cot_per_kg if m.valid else np.nan for m in result.measures])
    counts = summarize(result.measures)
    if not np.isfinite(cot).any():
        raise PWSFailed(f"evalPWS of {generator_path}: none of the {len(rows)} grid rollouts is valid "
                        f"({counts['n_fell']} fell, {counts['n_too_few_cycles']} too few cycles, "
                        f"{counts['n_no_progress']} no progress); points in {out / 'pws_points.csv'}")
    L, f = np.where(np.isfinite(cot), L, 1.0), np.where(np.isfinite(cot), f, 1.0)  # failed: ignored by CoT
    pws = eval_pws(L, f, cot, method=cfg.method, bin_width=cfg.bin_width)
    mee = OmegaConf.to_container(sim.get("mee"), resolve=True)
    unit = cot_unit(mee["name"])
    meta = {"generator": str(generator_path), "speed_from": cfg.speed_from, "kappa": float(cfg.kappa),
            "delay": float(cfg.delay), "counts": counts, "rollout": OmegaConf.to_container(cfg.rollout),
            "mee": mee, "warnings": list(warnings or [])}
    write_pws_json(out, pws, cot_unit=unit, meta=meta)
    if cfg.figures:
        from exoplore.analysis.figures import plot_pws_curves

        # the human curve only where the CoT is in joules
        joules = unit == "J/kg/m"
        plot_pws_curves({"simulation": pws}, out / "pws_curve.png", show_human=joules, ylabel=f"CoT ({unit})")
        write_speed_measures(result, out / "speed_measures.png", cfg.bin_width, show_cot_human=joules)
    log.info("PWS %.3f m/s (CoT %.3f %s) from %d valid of %d points -> %s", pws.pws, pws.cot_min, unit,
             int(np.isfinite(cot).sum()), cot.size, out)
    return pws


def _job_dirs(root: Path) -> list[Path]:
    """Hydra job directories (parents of ``.hydra/config.yaml``) under ``root``."""
    return sorted(p.parent.parent for p in root.rglob(".hydra/config.yaml"))


def _pending_generators(cfg: DictConfig) -> list[Path]:
    """select mode: the generators of the jobs to evaluate (no pws.json yet, or all with recompute)."""
    from exoplore.analysis.pws import PWS_FILE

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
    warnings = {}
    for path in paths:
        generator = load_checked_generator(path, key)
        try:
            warnings[str(path)] = check_gait_inputs(cfg, generator, simulation_config(cfg, generator), inputs)
        except ConfigError as err:
            raise ConfigError(f"{err} (generator {path})" if key == "select" else str(err)) from None
    return EvalPlan(samples=pws_samples(cfg), warnings=warnings)


def run_pws(cfg: DictConfig, out_dir: str | Path, rollout_fn: Callable[..., RolloutResult] = rollout,
            progress: bool = True, plan: EvalPlan | None = None) -> dict[str, Any]:
    """The ``pws.py`` app (module docstring)."""
    from exoplore.analysis.pws import PWS_FILE, select_mee_params, write_selection
    from exoplore.cli import fail

    plan = plan or check_pws(cfg)
    out = Path(out_dir)
    if cfg.generator is not None:
        try:
            pws = eval_generator_pws(cfg, cfg.generator, out, rollout_fn, progress,
                                     plan.warnings[str(cfg.generator)])
        except PWSFailed as err:
            fail(str(err))
        if cfg.write_beside_generator:
            from exoplore.analysis.pws import write_pws_json

            write_pws_json(Path(cfg.generator).parent, pws, meta={"generator": str(cfg.generator)})
        _track(cfg, out, "pws", {"pws": pws.pws, "cot_min": pws.cot_min, "n_invalid": pws.n_invalid})
        return {"pws": pws.pws, "cot_min": pws.cot_min, "out_dir": str(out)}

    root = Path(cfg.select)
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
        selection = select_mee_params(root, v_real=cfg.v_real)
    except ValueError as err:
        fail(f"pws select: {err}")
    files = write_selection(selection, out)
    summary = {"alpha": selection.alpha, "beta": selection.beta, "pws": selection.pws,
               "error": selection.error,
               "v_real": selection.v_real, "evaluated": evaluated, "jobs": selection.jobs,
               "files": {k: str(v) for k, v in files.items()}}
    (out / "selection.json").write_text(json.dumps(summary, indent=1, default=str))
    _track(cfg, out, "mee_selection", {"alpha": selection.alpha, "beta": selection.beta, "pws": selection.pws,
                                       "abs_error": selection.error})
    log.info("selected (alpha, beta) = (%s, %s): PWS %.3f m/s, |error| %.3f", selection.alpha, selection.beta,
             selection.pws, selection.error)
    return summary
