"""``sample.py``: Latin-hypercube rollouts of a generator -> a CoT dataset.

``run_sampling(cfg, out_dir)`` (paper Algorithm 3, lines 1-5):

1. the design: ``DatasetSpec(n_samples, bounds, method, seed)`` over the paper box (stride and
   cadence ratios, kappa N m, delay s) plus ``severity`` when the generator's pathology is not
   healthy (default range: the pathology group's training range);
2. the dataset directory (``dataset_dir``, default ``<run dir>/dataset``): created, or -- when it
   already holds a manifest -- checked against the design and resumed, so a killed run finishes
   with the same command plus ``dataset_dir=...`` and ends with exactly ``n_samples`` samples;
   one writer at a time holds it and the run dir (exoplore/apps/runlock.py);
3. the missing indices in batches of ``env.num_envs`` (regrouped by duration, :func:`batch_order`):
   one deterministic batched rollout each
   (:func:`exoplore.rollout.runner.rollout` on one env built once), CoT per sample per kg
   (``GaitMeasures.cot_per_kg``; NaN for a fall / too few cycles / no progress) in the unit of
   the simulation's metabolic model (J/kg/m for a physical one, "<model> units/kg/m" otherwise;
   docs/method.md sec. 11), one atomic shard per batch (:class:`CoTShardWriter`);
4. ``summary.json`` (in the run dir, copied into the dataset dir as ``sample_summary.json``;
   ``cot_unit`` names the CoT's unit).

Every input is checked before step 2 (:func:`check_sampling`): the box must lie inside the
generator's training ranges (exoplore/rollout/ranges.py) unless ``allow_extrapolation=true``, whose
warnings are written into the manifest (``warnings``) and the summary.

Beside the shards the app writes, per batch and *before* the shard, ``status-<lo>-<hi>.npz``
(``index``, ``reason`` = ok | fall | unstable | too_few_cycles | no_progress, ``measured_speed``,
``n_cycles``, ``cot_cv`` = CV of the per-cycle CoT; read and written by exoplore/optimize/dataset.py)
-- the dataset format keeps only inputs, speed and CoT, so why a row is NaN and its cycle-to-cycle
variability live here. A status file whose shard never landed (a kill in between) is ignored.
``sampler.json`` pins the generator (sha256) and the rollout options, so a resume cannot mix CoT
from two generators.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from exoplore.apps.cli import check_writable
from exoplore.apps.common import run_dir, track
from exoplore.apps.generator import (
    GeneratorSimConfig,
    RolloutOptionsConfig,
    build_env,
    check_gait_inputs,
    load_checked_generator,
    record_simulation,
    simulation_config,
    validate_eval,
)
from exoplore.apps.runlock import LOCK_FILE, run_dir_lock
from exoplore.atomic import TMP_SUFFIX
from exoplore.config import ConfigError, check
from exoplore.constants import CONTROL_KEYS, EXO_KEYS, GAIT_KEYS, SAMPLE_KEYS, SEVERITY
from exoplore.mee.base import cot_unit
from exoplore.optimize.dataset import (
    MANIFEST,
    CoTShardWriter,
    DatasetSpec,
    check_same_dataset,
    done_indices,
    missing_indices,
    read_status,
    write_status,
)
from exoplore.optimize.lhs import DEFAULT_BOUNDS, SAMPLING_METHODS, Box

log = logging.getLogger(__name__)

SAMPLER_META = "sampler.json"
SUMMARY = "summary.json"
DATASET_SUMMARY = "sample_summary.json"
SPEED_COLUMNS = ("commanded", "measured")
# A batch steps every sim until its longest sample ends (the slowest cadence), so samples of similar
# duration share a batch: windows of this many batches are sorted by duration. 1.30x fewer simulated
# seconds on the paper box (1.36x if the whole dataset were sorted), while a dataset cut short
# stays a fair subsample: at most one window is missing a part of its durations.
SORT_WINDOW_BATCHES = 8


@dataclass
class SampleAppConfig(GeneratorSimConfig):
    """Root of ``conf/sample.yaml`` (the training groups describe the simulation, as in rollout.py)."""

    generator: str = MISSING  # exported generator (a training run's generator.pt)
    n_samples: int = 5000  # paper: 5k-100k (impl: 100,000)
    method: str = "lhs"  # lhs (paper) | grid (k^d samples)
    seed: int = 42  # design seed (paper impl: 42); also the env seed
    bounds: dict[str, list[float]] = field(
        default_factory=lambda: {k: list(v) for k, v in DEFAULT_BOUNDS.items()}
    )
    dataset_dir: str | None = None  # null: <run dir>/dataset; an existing dataset dir resumes it
    allow_extrapolation: bool = False  # bounds beyond the generator's training ranges: warn (manifest)
    speed_column: str = "commanded"  # dataset 'speed': commanded (ratios, = the optimiser's) | measured
    rollout: RolloutOptionsConfig = field(default_factory=RolloutOptionsConfig)
    progress: bool = True  # tqdm bar over samples

    def __post_init__(self) -> None:
        super().__post_init__()
        check(
            not isinstance(self.n_samples, bool) and self.n_samples >= 1,
            "n_samples",
            self.n_samples,
            "an integer >= 1",
        )
        check(
            self.method in SAMPLING_METHODS.names(),
            "method",
            self.method,
            ", ".join(SAMPLING_METHODS.names()),
        )
        check(
            self.speed_column in SPEED_COLUMNS, "speed_column", self.speed_column, " or ".join(SPEED_COLUMNS)
        )
        check_bounds(self.bounds)


def check_bounds(bounds: Mapping[str, Any]) -> Box:
    """The box (reusing the optimiser's checks) with exactly the inputs a rollout understands."""
    try:
        box = Box.from_mapping(dict(bounds))
    except ValueError as err:
        raise ConfigError(str(err)) from None
    missing = [k for k in CONTROL_KEYS if k not in box.names]
    unknown = [k for k in box.names if k not in SAMPLE_KEYS]
    check(
        not missing and not unknown,
        "bounds",
        list(box.names),
        f"{', '.join(CONTROL_KEYS)} [+ {SEVERITY}] (missing {missing}, unknown {unknown})",
    )
    for name in EXO_KEYS:
        check(box.interval(name)[0] >= 0, f"bounds.{name}", list(box.interval(name)), "low >= 0")
    for name in GAIT_KEYS:
        check(box.interval(name)[0] > 0, f"bounds.{name}", list(box.interval(name)), "low > 0 (ratios)")
    return box


def design_bounds(bounds: Mapping[str, Any], pathology: Any) -> dict[str, list[float]]:
    """``bounds`` plus the severity axis of a non-healthy pathology (its training range by default).

    ``pathology`` is the simulation's pathology group. A healthy generator has no severity axis;
    an explicit ``bounds.severity`` must lie inside the preset's range.
    """
    from exoplore.pathology import make_pathology

    out = {k: [float(v) for v in pair] for k, pair in dict(bounds).items()}
    setup = make_pathology(
        OmegaConf.to_container(pathology, resolve=True)
        if OmegaConf.is_config(pathology)
        else (pathology or "healthy")
    )
    preset, sampler = setup.preset, setup.sampler
    if preset.kind == "none":
        check(
            SEVERITY not in out,
            "bounds.severity",
            out.get(SEVERITY),
            f"absent: the generator's pathology is '{preset.name}' (no severity to sample)",
        )
    elif SEVERITY in out:
        preset.check_severity(out[SEVERITY])
    else:
        low, high = float(sampler.low), float(sampler.high)
        check(
            low < high,
            "pathology.severity",
            [low, high],
            "a [low, high] training range to sample, or give bounds.severity=[low,high]",
        )
        out[SEVERITY] = [low, high]
    check_bounds(out)
    return out


def failure_reason(measure, trajectory) -> str:
    """ok | fall | unstable (the env's termination) | too_few_cycles | no_progress."""
    if measure.fell:
        return str((trajectory.meta or {}).get("termination", "fall")) if trajectory is not None else "fall"
    return str(measure.status)


def batch_columns(inputs: Mapping[str, np.ndarray], result, speed_column: str) -> tuple[dict, dict]:
    """(shard columns, status columns) of one rolled-out batch, in the batch's order."""
    ms = result.measures
    cot = np.array([m.cot_per_kg if m.valid else np.nan for m in ms], dtype=float)
    measured = np.array([m.speed if m.valid else np.nan for m in ms], dtype=float)
    cols = {k: np.asarray(v, dtype=float) for k, v in inputs.items()}
    cols["cot"] = cot
    if speed_column == "measured":
        cols["speed"] = measured
    status = {
        "reason": np.array([failure_reason(m, t) for m, t in zip(ms, result.trajectories, strict=True)]),
        "measured_speed": measured,
        "n_cycles": np.array([m.n_cycles for m in ms], dtype=np.int64),
        "cot_cv": np.array([m.cot_cv if m.valid else np.nan for m in ms], dtype=float),
    }
    return cols, status


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


PINNED = ("generator_sha256", "rollout", "speed_column")


def check_pin(dataset_dir: Path, meta: dict) -> None:
    """Refuse to resume a dataset made by another generator or rollout options (reads only)."""
    path = dataset_dir / SAMPLER_META
    if not path.is_file():
        return
    old = json.loads(path.read_text())
    diff = [k for k in PINNED if old.get(k) != meta.get(k)]
    if diff:
        existing, requested = [old.get(k) for k in diff], [meta.get(k) for k in diff]
        raise ConfigError(
            f"dataset_dir={str(dataset_dir)!r} was sampled with another {', '.join(diff)} "
            f"(existing {existing}, requested {requested}); "
            "use a new dataset_dir or the original generator and settings to resume"
        )


def pin_sampler(dataset_dir: Path, meta: dict) -> None:
    """Write ``sampler.json``, or refuse to resume a dataset made by another generator/options."""
    check_pin(dataset_dir, meta)
    path = dataset_dir / SAMPLER_META
    if not path.is_file():
        dataset_dir.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(meta, indent=1))


def dataset_counts(dataset_dir: Path, n_samples: int) -> dict[str, Any]:
    """What the dataset holds now: done / failed samples and failures by reason."""
    done = done_indices(dataset_dir)
    status = read_status(dataset_dir)
    reasons: dict[str, int] = {}
    if status is not None:
        names, counts = np.unique(status["reason"], return_counts=True)
        reasons = {str(n): int(c) for n, c in zip(names, counts, strict=True)}
    n_failed = sum(c for r, c in reasons.items() if r != "ok")
    return {
        "n_requested": int(n_samples),
        "n_done": int(done.size),
        "n_missing": int(n_samples - done.size),
        "n_valid": int(reasons.get("ok", 0)),
        "n_failed": int(n_failed),
        "failures": {r: c for r, c in reasons.items() if r != "ok"},
        "n_without_status": int(done.size - (0 if status is None else status["index"].size)),
    }


@dataclass
class SamplingPlan:
    """What :func:`check_sampling` found: everything the rollouts need, checked."""

    generator: Any
    sim: DictConfig
    spec: DatasetSpec
    dataset_dir: Path | None  # None: not known yet (the pre-check)
    pin: dict


def box_inputs(bounds: Mapping[str, Any]) -> list[tuple[str, str, Any]]:
    """The design box as (rollout input, key, [low, high]) triples for exoplore/rollout/ranges.py."""
    return [(name, f"bounds.{name}", list(pair)) for name, pair in bounds.items()]


def check_sampling(cfg: DictConfig, out_dir: str | Path | None = None) -> SamplingPlan:
    """Every input of sample.py before any rollout: config, generator, box against the generator's
    training ranges, design, dataset dir (writable; a resume must match it). Without ``out_dir``
    (the pre-check, before Hydra makes the run dir) a default dataset dir is not checked: it
    will be a new folder of the run dir."""
    validate_eval(cfg)  # schema, ranges and the training groups, as rollout.py and pws.py
    generator = load_checked_generator(cfg.generator)
    sim = simulation_config(cfg, generator)
    bounds = design_bounds(cfg.bounds, sim.get("pathology"))
    warnings = check_gait_inputs(cfg, generator, sim, box_inputs(bounds))
    spec = DatasetSpec(int(cfg.n_samples), bounds, str(cfg.method), int(cfg.seed), warnings=warnings)
    spec.design()  # e.g. a grid size that is not k^d fails here, not after the first batch
    pin = {
        "generator": str(cfg.generator),
        "generator_sha256": file_sha256(cfg.generator),
        "rollout": OmegaConf.to_container(cfg.rollout, resolve=True),
        "speed_column": str(cfg.speed_column),
    }
    given = cfg.get("dataset_dir")
    dataset_dir = Path(given) if given else None if out_dir is None else Path(out_dir) / "dataset"
    if dataset_dir is not None:
        check_writable("dataset_dir", dataset_dir)
        check_dataset_dir(dataset_dir)
        check_pin(dataset_dir, pin)
        if check_same_dataset(dataset_dir, spec) is not None:
            missing_indices(dataset_dir, spec.n_samples)  # its shards readable, their indices in range
    return SamplingPlan(generator, sim, spec, dataset_dir, pin)


def check_dataset_dir(dataset_dir: Path) -> None:
    """An existing ``dataset_dir`` is a dataset to resume (it has a manifest) or holds only what a
    run killed before writing its manifest leaves (the writer lock, sampler.json, temp files):
    shards are never written into a folder of other files, and shards without their manifest
    are not taken for a new design's samples."""
    if not dataset_dir.is_dir() or (dataset_dir / MANIFEST).is_file():
        return
    leftovers = {LOCK_FILE, SAMPLER_META}
    foreign = sorted(
        p.name for p in dataset_dir.iterdir() if p.name not in leftovers and not p.name.endswith(TMP_SUFFIX)
    )
    check(
        not foreign,
        "dataset_dir",
        str(dataset_dir),
        f"a new or empty directory, or a dataset of sample.py to resume (this one holds "
        f"{', '.join(foreign[:3])}{', ...' if len(foreign) > 3 else ''} and no {MANIFEST})",
    )


@dataclass
class SamplingStats:
    """What this run simulated: samples, failed samples, physics steps and the rollout wall time."""

    n_sim: int = 0
    n_nan: int = 0
    phys_steps: int = 0
    wall: float = 0.0


def run_sampling(
    cfg: DictConfig,
    out_dir: str | Path,
    *,
    progress: bool | None = None,
    on_batch: Callable[[np.ndarray], None] | None = None,
    rollout_fn: Callable[..., Any] | None = None,
    plan: SamplingPlan | None = None,
) -> dict[str, Any]:
    """The work of ``sample.py`` (module docstring); returns the summary written to summary.json.

    ``on_batch(index)`` is called after each shard is written (progress hooks, tests that
    interrupt a run); ``rollout_fn`` replaces :func:`~exoplore.rollout.runner.rollout`;
    ``plan`` is :func:`check_sampling`'s result (computed here when not given).
    """
    plan = plan or check_sampling(cfg, out_dir)
    spec, dataset_dir = plan.spec, plan.dataset_dir
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pin_sampler(dataset_dir, plan.pin)
    writer = CoTShardWriter(dataset_dir, spec)
    todo = writer.missing()
    if todo.size < spec.n_samples:
        log.info(
            "resuming %s: %d of %d samples done, %d to go",
            dataset_dir,
            spec.n_samples - todo.size,
            spec.n_samples,
            todo.size,
        )
    show = cfg.get("progress", True) if progress is None else progress
    stats = simulate(cfg, plan, writer, todo, show, on_batch, rollout_fn) if todo.size else SamplingStats()
    summary = write_summary(cfg, plan, stats, out)
    log.info(
        "%s: %d of %d samples done (%d failed: %s); this run %d samples at %s samples/s",
        dataset_dir,
        summary["n_done"],
        spec.n_samples,
        summary["n_failed"],
        summary["failures"],
        stats.n_sim,
        summary["samples_per_s"],
    )
    return summary


def batch_order(todo: np.ndarray, durations: np.ndarray, batch: int) -> np.ndarray:
    """``todo`` reordered so that each run of ``batch`` indices holds samples of similar duration:
    consecutive windows of ``SORT_WINDOW_BATCHES`` batches, each sorted longest first (stable).
    ``durations[i]`` is the duration of ``todo[i]``; the set of indices in a window is unchanged."""
    window = batch * SORT_WINDOW_BATCHES
    parts = [
        todo[lo : lo + window][np.argsort(-durations[lo : lo + window], kind="stable")]
        for lo in range(0, todo.size, window)
    ]
    return np.concatenate(parts) if parts else todo


def simulate(
    cfg: DictConfig,
    plan: SamplingPlan,
    writer: CoTShardWriter,
    todo: np.ndarray,
    show: bool,
    on_batch: Callable[[np.ndarray], None] | None,
    rollout_fn: Callable[..., Any] | None,
) -> SamplingStats:
    """Roll the ``todo`` indices out in batches of ``env.num_envs`` on one env, a status file and a
    shard per batch."""
    from tqdm.auto import tqdm

    from exoplore.rollout.runner import RolloutOptions, rollout

    rollout_fn = rollout_fn or rollout
    generator, sim, spec, dataset_dir = plan.generator, plan.sim, plan.spec, plan.dataset_dir
    options = RolloutOptions.from_config(cfg.rollout)
    durations = options.durations(writer.inputs(todo)["cadence_ratio"])
    env = build_env(generator, sim, min(int(sim.env.num_envs), todo.size), float(durations.max()) + 1.0)
    todo = batch_order(todo, durations, env.num_envs)
    substeps = round(env.sim.dt_control / env.sim.model.opt.timestep)
    bar = tqdm(
        total=spec.n_samples,
        initial=spec.n_samples - todo.size,
        desc="samples",
        unit="sample",
        disable=not show,
    )
    stats = SamplingStats()
    start = time.perf_counter()
    try:
        for lo in range(0, todo.size, env.num_envs):
            index = todo[lo : lo + env.num_envs]
            inputs = writer.inputs(index)
            result = rollout_fn(generator, sim, inputs, options=options, env=env, progress=False)
            cols, status = batch_columns(inputs, result, str(cfg.speed_column))
            write_status(dataset_dir, index, status)  # before the shard: a status never outlives it
            writer.write(index, cols)
            stats.n_sim += index.size
            stats.n_nan += int(np.isnan(cols["cot"]).sum())
            # the batch steps every sim until the last one ends (falls included)
            stats.phys_steps += max(t.n_samples - 1 for t in result.trajectories) * env.num_envs * substeps
            bar.update(index.size)
            bar.set_postfix(failed=stats.n_nan, refresh=False)
            if on_batch is not None:
                on_batch(index)
    finally:
        stats.wall = time.perf_counter() - start
        bar.close()
        env.close()
    return stats


def write_summary(cfg: DictConfig, plan: SamplingPlan, stats: SamplingStats, out: Path) -> dict[str, Any]:
    """summary.json in the run dir and the dataset dir, and the tracker's record of it."""
    spec, dataset_dir, wall = plan.spec, plan.dataset_dir, stats.wall
    counts = dataset_counts(dataset_dir, spec.n_samples)
    summary = {
        **counts,
        "dataset_dir": str(dataset_dir),
        "generator": str(cfg.generator),
        "inputs": list(spec.input_names),
        "cot_unit": cot_unit(str(OmegaConf.select(plan.sim, "mee.name", default="alpha_beta"))),
        "bounds": spec.bounds,
        "method": spec.method,
        "seed": spec.seed,
        "warnings": list(spec.warnings),
        "n_simulated_this_run": int(stats.n_sim),
        "n_failed_this_run": int(stats.n_nan),
        "rollout_wall_s": round(wall, 3),
        "samples_per_s": round(stats.n_sim / wall, 3) if wall > 0 else None,
        "physics_steps_per_s": round(stats.phys_steps / wall, 1) if wall > 0 else None,
    }
    text = json.dumps(summary, indent=1)
    (out / SUMMARY).write_text(text)
    (dataset_dir / DATASET_SUMMARY).write_text(text)
    metrics = ("n_done", "n_valid", "n_failed", "samples_per_s")
    track(cfg, out, "sample", {k: float(summary[k]) for k in metrics if summary.get(k) is not None})
    return summary


def check_task(cfg: DictConfig) -> SamplingPlan:
    """:func:`check_sampling` in the Hydra task, with its run dir (the default dataset dir's parent)."""
    return check_sampling(cfg, run_dir())


def work(cfg: DictConfig, plan: SamplingPlan) -> dict[str, Any]:
    """The ``sample.py`` task's work on :func:`check_task`'s plan: the sampling, with one writer in
    the run dir and in the dataset dir (exoplore/apps/runlock.py)."""
    with run_dir_lock(run_dir()), run_dir_lock(plan.dataset_dir, "dataset_dir"):
        record_simulation(cfg, [plan.sim])  # .hydra/config.yaml: the groups simulated, not the defaults
        return run_sampling(cfg, run_dir(), plan=plan)


ConfigStore.instance().store(name="sample_schema", node=SampleAppConfig)
