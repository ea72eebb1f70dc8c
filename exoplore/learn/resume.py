"""Which checkpoint a training run continues from, and when it refuses to continue.

Why: a checkpoint silently resumed under another config trains a different problem (another
exo, pathology or reward) on top of the old weights, and a changed network width only fails
deep in torch. So a resume compares the checkpoint's stored config with the new one and
refuses any difference outside :data:`RESUME_SAFE_KEYS` with one :class:`ConfigError` listing
the keys. A run dir whose checkpoints are all invalid is refused too (naming the files), instead
of restarting at iteration 0 over its old logs and generator; ``resume=fresh`` starts over
explicitly and clears them.

Safe keys change how long and where a run goes, how it logs, and the optimisers' step sizes,
which the trainer reads from the config at every update (the PPO lr per iteration, the MCN lr
set again after loading): nothing the checkpoint's tensors or the learning problem depend on.
``env.num_envs`` is safe too: the checkpoint holds no per-simulation state (a resumed run starts
fresh episodes anyway). The root assist's schedule (``assist.decay``, ``length_frac``,
``min_interval``, ``off_below``, ``min_terms``) is safe like a learning-rate schedule: the
checkpoint holds its level and gate state, the config only says when it next decays; its gains
are not. The start-phase sampler (``env.phase0_sampler``) is a curriculum over which starts
episodes get, like the gait spread: its statistics are in the checkpoint (a changed bin count
starts them afresh). ``seed`` is not (the run would no longer be the seeded run it names).

The stored config is data: it is only compared, never built, and read without calling a
resolver (registry.read_stored_config); a ``_target_`` in it stays text, compared with the
run's own config, which is what the trainer builds.
"""

from __future__ import annotations

import logging
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from exoplore.config import ConfigError, TrainConfig, config_dict
from exoplore.learn.checkpoint import CheckpointError, list_checkpoints, read_checkpoint, scan_checkpoints
from exoplore.registry import read_stored_config

log = logging.getLogger(__name__)

CHECKPOINT_DIR = "checkpoints"
GENERATOR_FILE = "generator.pt"
LOG_DIRS = ("logs", "wandb")  # what the trackers write into a run dir (exoplore/tracking.py)
FRESH = "fresh"  # resume=fresh: start over in this run dir, deleting its checkpoints, logs and export
# Config keys (or whole subtrees) a resumed run may change; see the module docstring for why.
RESUME_SAFE_KEYS = (
    "iterations",
    "checkpoint_every",
    "torch_threads",
    "update_threads",
    "resume",
    "init_from",
    "experiment_name",
    "logger",
    "collector",  # where the env steps run: the checkpoint holds no per-worker state
    "env.physics_threads",
    "env.num_envs",
    "env.phase0_sampler",
    "ppo.lr",
    "ppo.lr_final",
    "ppo.lr_decay_iters",
    "ppo.epochs",
    "ppo.minibatch_size",
    "ppo.max_grad_norm",
    "mcn.lr",
    "mcn.epochs",
    "mcn.minibatch_size",
    "mcn.max_grad_norm",
    "assist.decay",
    "assist.length_frac",
    "assist.min_interval",
    "assist.off_below",
    "assist.min_terms",
)
MISSING = "<absent>"
MAX_VALUE_CHARS = 40


@dataclass
class ResumePoint:
    """A checkpoint to continue from: its state, the iteration it ends and where it was found."""

    state: dict[str, Any]
    iteration: int
    source: Path


def find_resume(cfg: TrainConfig, run_dir: str | Path) -> ResumePoint | None:
    """The checkpoint this run continues from, or None to start at iteration 0.

    The run dir's own newest valid checkpoint comes first, then ``cfg.resume`` (a checkpoint
    file, a folder of them or a run dir). Raises :class:`ConfigError` when the run dir holds
    only invalid checkpoints or the checkpoint's config differs in a key that is not safe.
    """
    run_dir = Path(run_dir)
    resume = cfg.resume
    if resume == FRESH:
        start_fresh(run_dir)
        return None
    point = _from_folder(run_dir / CHECKPOINT_DIR, run_dir / CHECKPOINT_DIR)
    if point is None and resume:
        point = _from_resume_path(resume)
    if point is not None:
        check_compatible(point, cfg)
    return point


def start_fresh(run_dir: Path) -> None:
    """Delete the run dir's checkpoints, logs and generator export (``resume=fresh``)."""
    removed = [p for _, p in list_checkpoints(run_dir / CHECKPOINT_DIR)]
    for path in removed:
        path.unlink(missing_ok=True)
    for name in LOG_DIRS:
        if (run_dir / name).is_dir():
            shutil.rmtree(run_dir / name)
            removed.append(run_dir / name)
    if (run_dir / GENERATOR_FILE).is_file():
        (run_dir / GENERATOR_FILE).unlink()
        removed.append(run_dir / GENERATOR_FILE)
    if removed:
        log.warning(
            "resume=%s: starting over in %s; removed %s", FRESH, run_dir, ", ".join(p.name for p in removed)
        )


def _from_folder(folder: Path, source: Path) -> ResumePoint | None:
    """The newest valid checkpoint of ``folder``; refuses a folder whose checkpoints are all invalid."""
    found, invalid = scan_checkpoints(folder)
    if found is None and invalid:
        bad = ", ".join(f"{p.name} ({why})" for p, why in invalid)
        raise ConfigError(
            f"{folder} holds no valid checkpoint: {bad}; pass resume={FRESH} to start over "
            "(it deletes them, the logs and generator.pt) or remove them"
        )
    for path, why in invalid:
        log.warning("skipping invalid checkpoint %s: %s", path, why)
    return None if found is None else ResumePoint(found[0], found[1], source)


def find_init(init_from: str) -> ResumePoint:
    """``init_from=PATH``: the checkpoint whose networks start a new run (no config check: the
    point is to fine-tune under another config; the network shapes are checked on loading)."""
    try:
        return _from_resume_path(str(init_from), key="init_from")
    except FileNotFoundError as err:
        raise ConfigError(str(err)) from None


def _from_resume_path(resume: str, key: str = "resume") -> ResumePoint:
    """``resume=PATH``: a checkpoint file, a folder of them or a run dir holding ``checkpoints/``."""
    path = Path(resume).expanduser()
    if path.is_file():
        try:
            state, step = read_checkpoint(path)
        except CheckpointError as err:
            raise ConfigError(f"{key}={resume!r} is not a valid checkpoint: {err}") from None
        return ResumePoint(state, step, path)
    for folder in (path, path / CHECKPOINT_DIR):
        point = _from_folder(folder, folder)
        if point is not None:
            return point
    if not path.exists() and "/" not in resume:  # a bare word: a misspelt keyword rather than a path
        allowed = f"'{FRESH}', " if key == "resume" else ""
        raise ConfigError(
            f"{key}={resume!r} is not allowed; allowed: {allowed}a checkpoint file, "
            "a folder of ckpt_<step>.pt files or a run dir"
        )
    raise FileNotFoundError(
        f"{key}={resume!r}: no valid checkpoint there (a ckpt_<step>.pt file, "
        f"a folder of them, or a run dir with {CHECKPOINT_DIR}/)"
    )


# ------------------------------------------------------------------------------ compatibility
def check_compatible(point: ResumePoint, cfg: TrainConfig) -> None:
    """Refuse to resume ``point`` under ``cfg`` if they differ outside :data:`RESUME_SAFE_KEYS`."""
    stored = stored_config(point.state, f"resume: {point.source}")
    if stored is None:
        log.warning("%s stores no config: resuming without checking that it matches", point.source)
        return
    current = config_dict(cfg)
    differing = [k for k in config_differences(stored, current) if not is_safe(k)]
    if differing:
        old, new = flatten(stored), flatten(current)
        changes = ", ".join(
            f"{k} ({short(old.get(k, MISSING))} -> {short(new.get(k, MISSING))})" for k in differing
        )
        raise ConfigError(
            f"resume: {point.source} (iteration {point.iteration}) was trained with another "
            f"config; differing keys: {changes}; a resume may change only "
            f"{', '.join(RESUME_SAFE_KEYS)}; use another run dir (hydra.run.dir=...) for "
            f"this config, or resume={FRESH} to start over here"
        )


def stored_config(state: dict[str, Any], source: str = "the checkpoint") -> dict[str, Any] | None:
    """The checkpoint's config (stored as YAML by ``Trainer.state_dict``), or None if it has none.

    Read as data (module docstring): one that calls a resolver or is not a YAML mapping is a
    ConfigError naming ``source``, not a resume without the check."""
    text = state.get("config")
    if not isinstance(text, str) or not text.strip():
        return None
    node = OmegaConf.create(read_stored_config(text, source, code_keys=True))
    try:  # a key added since it was stored reads as its schema default (the old behaviour)
        node = OmegaConf.merge(OmegaConf.structured(TrainConfig), node)
    except Exception:  # noqa: BLE001 - a config the schema cannot take is compared as stored
        pass
    return as_dict(node)


def as_dict(cfg: DictConfig) -> dict[str, Any]:
    """Plain nested dict of a stored config, resolved where its interpolations resolve."""
    try:
        return OmegaConf.to_container(cfg, resolve=True)
    except Exception:  # noqa: BLE001 - e.g. ${hydra:...} outside a Hydra job: compare as written
        return OmegaConf.to_container(cfg, resolve=False)


def flatten(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a.b": leaf}`` for every leaf of a nested dict (lists are leaves: shapes compare whole)."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and value:
            out.update(flatten(value, f"{name}."))
        else:
            out[name] = value
    return out


def config_differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """Dotted keys whose value differs, or that only one of the two configs has, sorted."""
    a, b = flatten(old), flatten(new)
    return sorted(k for k in a.keys() | b.keys() if a.get(k, MISSING) != b.get(k, MISSING))


def is_safe(key: str) -> bool:
    return any(key == safe or key.startswith(f"{safe}.") for safe in RESUME_SAFE_KEYS)


def short(value: Any) -> str:
    text = repr(value) if value is not MISSING else MISSING
    return text if len(text) <= MAX_VALUE_CHARS else f"{text[: MAX_VALUE_CHARS - 3]}..."
