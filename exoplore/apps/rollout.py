"""``rollout.py``: roll an exported generator out on ``samples`` (or the single ``stride, cadence,
kappa, delay, severity``) and write into the run dir:
``trajectories/sample_<i>.npz|.json`` (the trajectory format), ``measures.csv`` (one row per
sample), ``summary.json`` (valid / fell counts), figures of the kept cycles of each valid
sample (``kinematics_<i>.png`` joint angles in degrees, ``activations_<i>.png`` heat map, each
with its CSV) and, with ``video.enabled``, ``video_<i>.mp4|gif``.

Every input is checked first (:func:`check_rollout`: config, generator file, samples against
the generator's training ranges, exoplore/rollout/ranges.py); the warnings of an allowed
extrapolation go into summary.json. The simulation groups: exoplore/apps/generator.py.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from exoplore.apps.cli import run_checked
from exoplore.apps.common import run_dir, track
from exoplore.apps.generator import (
    EvalPlan,
    GeneratorSimConfig,
    RolloutOptionsConfig,
    check_gait_inputs,
    load_checked_generator,
    simulation_config,
    validate_eval,
)
from exoplore.config import check
from exoplore.tables import write_rows

if TYPE_CHECKING:
    from exoplore.rollout.runner import RolloutResult

log = logging.getLogger(__name__)

VALIDATED_JOINTS = ("hip_flexion", "knee_angle", "ankle_angle")  # the paper's validation (R 0.89-0.97)


@dataclass
class VideoConfig:
    """Offscreen video of one rollout (exoplore/analysis/video.py)."""

    enabled: bool = False
    sample: int = 0  # index of the sample to film
    format: str = "mp4"  # mp4 (imageio-ffmpeg) | gif (pillow)
    fps: int = 25
    width: int = 640
    height: int = 480
    max_seconds: float | None = None  # film only the first seconds; null = all
    distance: float = 3.5  # camera distance (m), following the pelvis
    azimuth: float = 90.0  # deg; 90 = side view of a walk along +x
    elevation: float = -10.0

    def __post_init__(self) -> None:
        check(self.sample >= 0, "video.sample", self.sample, "a sample index >= 0")
        check(self.format in ("mp4", "gif"), "video.format", self.format, "'mp4' or 'gif'")
        check(1 <= self.fps <= 120, "video.fps", self.fps, "[1, 120]")
        check(
            16 <= self.width <= 4096 and 16 <= self.height <= 4096,
            "video.width/height",
            (self.width, self.height),
            "[16, 4096] pixels",
        )
        check(
            self.max_seconds is None or self.max_seconds > 0,
            "video.max_seconds",
            self.max_seconds,
            "> 0 s or null",
        )
        check(self.distance > 0, "video.distance", self.distance, "> 0 m")


@dataclass
class RolloutAppConfig(GeneratorSimConfig):
    """Root of ``conf/rollout.yaml``: roll a generator out on one or several gait samples."""

    generator: str = MISSING  # path of an exported generator (a training run's generator.pt)
    stride_ratio: float = 1.0  # x 1.34 m stride
    cadence_ratio: float = 1.0  # x 1/1.1 s cycle
    kappa: float = 0.0  # exo gain (N m)
    delay: float = 0.0  # exo delay (s)
    severity: float | None = None  # pathology severity; null = the pathology group's sampler
    allow_extrapolation: bool = False  # inputs outside the generator's training ranges: warn, not fail
    samples: Any = None  # list of {stride_ratio, cadence_ratio, kappa, delay, severity}; overrides the above
    rollout: RolloutOptionsConfig = field(default_factory=RolloutOptionsConfig)
    figures: bool = True
    video: VideoConfig = field(default_factory=VideoConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        check(
            self.samples is None or (isinstance(self.samples, list) and len(self.samples) > 0),
            "samples",
            self.samples,
            "null or a non-empty list of {stride_ratio, cadence_ratio, kappa, delay, severity}",
        )


def _samples(cfg: DictConfig) -> list[dict]:
    if cfg.get("samples"):
        return [dict(s) for s in OmegaConf.to_container(cfg.samples, resolve=True)]
    return [
        {
            "stride_ratio": cfg.stride_ratio,
            "cadence_ratio": cfg.cadence_ratio,
            "kappa": cfg.kappa,
            "delay": cfg.delay,
            "severity": cfg.severity,
        }
    ]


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
    files["kinematics"] = plot_cycle_curves(
        sim,
        out_dir / f"kinematics_{i}.png",
        reference=reference,
        variables=leg or None,
        ylabel="angle (deg)",
        scale=180.0 / np.pi,
    )["png"]
    rows = validation_rows(sim, reference)
    files["validation"] = write_rows(out_dir / f"validation_{i}.csv", rows)
    if "grf" in prof.curves:  # [C, n, 3, 2] body weights; the vertical axis of both feet
        grf = prof.curves["grf"]
        vertical = {"vertical GRF right": grf[..., 2, 0], "vertical GRF left": grf[..., 2, 1]}
        files["grf"] = plot_cycle_curves(vertical, out_dir / f"grf_{i}.png", ylabel="body weights")["png"]
    files["activations"] = plot_activation_heatmap(
        prof.curves["activations"], traj.muscle_names, out_dir / f"activations_{i}.png"
    )["png"]
    return files, rows


def sample_inputs(cfg: DictConfig, samples: list[dict]) -> list[tuple[str, str, Any]]:
    """The (input, key, value) triples of rollout samples: ``kappa`` or ``samples[i].kappa``."""
    from exoplore.rollout.runner import SAMPLE_KEYS, normalize_samples

    columns = normalize_samples(samples)  # ValueError naming the sample for a bad or missing value
    prefix = (lambda i: f"samples[{i}].") if cfg.get("samples") else (lambda i: "")
    return [(k, f"{prefix(i)}{k}", float(columns[k][i])) for i in range(len(samples)) for k in SAMPLE_KEYS]


def check_rollout(cfg: DictConfig) -> EvalPlan:
    """Every input of rollout.py before any rollout: config, generator file, samples and ranges."""
    validate_eval(cfg)
    samples = _samples(cfg)
    video = cfg.video
    check(
        not video.enabled or video.sample < len(samples),
        "video.sample",
        video.sample,
        f"a sample index in [0, {len(samples)})",
    )
    generator = load_checked_generator(cfg.generator)
    sim = simulation_config(cfg, generator)
    warnings = check_gait_inputs(cfg, generator, sim, sample_inputs(cfg, samples))
    return EvalPlan(generator, sim, samples, {str(cfg.generator): warnings})


def run_rollout(
    cfg: DictConfig, out_dir: str | Path, progress: bool = True, plan: EvalPlan | None = None
) -> dict[str, Any]:
    """The work of ``rollout.py`` (module docstring); returns the summary written to summary.json."""
    from exoplore.rollout.cycles import summarize
    from exoplore.rollout.runner import RolloutOptions, measures_rows, rollout
    from exoplore.rollout.trajectory import save_trajectory

    plan = plan or check_rollout(cfg)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    video = cfg.video
    result = rollout(
        plan.generator,
        plan.sim,
        plan.samples,
        options=RolloutOptions.from_config(cfg.rollout),
        progress=progress,
        record_qpos=[video.sample] if video.enabled else (),
    )
    for i, traj in enumerate(result.trajectories):
        save_trajectory(traj, out / "trajectories" / f"sample_{i}")
    write_rows(out / "measures.csv", measures_rows(result))
    summary = {
        **summarize(result.measures),
        "generator": str(cfg.generator),
        "warnings": plan.warnings[str(cfg.generator)],
        "files": {},
        "validation": {},
    }
    if cfg.figures:
        for i, m in enumerate(result.measures):
            if m.valid:
                files, rows = write_cycle_figures(result, i, out)
                summary["files"][f"sample_{i}"] = {k: str(p) for k, p in files.items()}
                summary["validation"][f"sample_{i}"] = rows
    if video.enabled:
        summary["files"]["video"] = str(write_video(result, video, out))
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    track(cfg, out, "rollout", {k: summary[k] for k in ("n_samples", "n_valid", "n_fell")})
    log.info(
        "%d samples: %d valid, %d fell -> %s",
        summary["n_samples"],
        summary["n_valid"],
        summary["n_fell"],
        out,
    )
    return summary


def write_video(result: RolloutResult, video: DictConfig, out: Path) -> Path:
    """The video of sample ``video.sample`` (its qpos was recorded by the rollout)."""
    from exoplore.analysis.video import render_rollout

    i = int(video.sample)
    return render_rollout(
        result.model,
        result.qpos[i],
        result.trajectories[i].time,
        out / f"video_{i}.{video.format}",
        fps=video.fps,
        width=video.width,
        height=video.height,
        max_seconds=video.max_seconds,
        distance=video.distance,
        azimuth=video.azimuth,
        elevation=video.elevation,
    )


def run(cfg: DictConfig) -> dict[str, Any]:
    """The ``rollout.py`` app: every check, then the rollouts into the Hydra run dir."""
    return run_checked(lambda: check_rollout(cfg), lambda plan: run_rollout(cfg, run_dir(), plan=plan))


ConfigStore.instance().store(name="rollout_schema", node=RolloutAppConfig)
