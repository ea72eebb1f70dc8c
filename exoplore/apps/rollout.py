"""``rollout.py``: roll an exported generator out on ``samples`` (or the single ``stride, cadence,
kappa, delay, severity``) and write into the run dir:
``trajectories/sample_<i>.npz|.json`` (the trajectory format), ``measures.csv`` (one row per
sample; valid samples also carry their gait features), ``summary.json`` (valid / fell counts,
validation, gait features), figures of the kept cycles of each valid sample
(``kinematics_<i>.png`` joint angles in degrees, ``grf_<i>.png`` ground reaction forces in body
weights, both against the independent human data; ``activations_<i>.png`` heat map; each with
its CSV), ``validation_<i>.csv`` and ``gait_features_<i>.csv`` (:func:`validation_rows`,
:func:`gait_features`) and, with ``video.enabled``, ``video_<i>.mp4|gif``.

Validation: each side over its own cycles (heel strike to heel strike), the mean simulated cycle
of every :func:`validated_variables` channel scored with the paper appendix's NRMSE / Pearson R /
NDTW against the human motion capture (``human_*``;
:func:`exoplore.analysis.references.human_cycle_reference`) and against the reference gait the
policy tracks (``target_*``: how closely it follows its own target, not a human match).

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

from exoplore.apps.common import run_dir, track
from exoplore.apps.generator import (
    EvalPlan,
    GeneratorSimConfig,
    RolloutOptionsConfig,
    check_gait_inputs,
    load_checked_generator,
    record_simulation,
    simulation_config,
    validate_eval,
)
from exoplore.config import check
from exoplore.constants import SAMPLE_KEYS
from exoplore.mee.base import cot_unit
from exoplore.tables import write_rows

if TYPE_CHECKING:
    from exoplore.rollout.runner import RolloutResult

log = logging.getLogger(__name__)

# the paper appendix's kinematics and GRF (its R: 0.89-0.97 at hip flexion, knee and ankle)
VALIDATED_JOINTS = ("hip_flexion", "hip_adduction", "hip_rotation", "knee_angle", "ankle_angle")
VALIDATED_GRF_AXES = ("anterior_posterior", "medial_lateral", "vertical")  # trajectory.GRF_AXES
METRICS = ("nrmse", "r", "ndtw")


@dataclass
class VideoConfig:
    """Offscreen video of one rollout (exoplore/analysis/video.py; MUJOCO_GL=egl)."""

    enabled: bool = True  # video.enabled=false skips it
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
    stride_ratio: float = 1.0  # x 1.34 m stride; step length = 0.67 m x ratio
    cadence_ratio: float = 1.0  # x 1/1.1 s cycle; step frequency = 1.82 steps/s x ratio
    kappa: float = 0.0  # exo gain (N m)
    delay: float = 0.0  # exo delay (s)
    severity: float | None = None  # pathology severity; null = the pathology group's sampler
    allow_extrapolation: bool = False  # inputs outside the generator's training ranges: warn, not fail
    samples: Any = None  # list of {stride_ratio, cadence_ratio, kappa, delay, severity}; overrides the above
    rollout: RolloutOptionsConfig = field(default_factory=RolloutOptionsConfig)
    figures: bool = True
    # the human reference the validation scores against: opensim_subject01 | schreiber2019
    # (exoplore/data/human/README.md)
    human_data: str = "opensim_subject01"
    video: VideoConfig = field(default_factory=VideoConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        from exoplore.analysis.references import HUMAN_DATASETS

        check(
            self.human_data in HUMAN_DATASETS,
            "human_data",
            self.human_data,
            f"one of {', '.join(HUMAN_DATASETS)}",
        )
        check(
            self.samples is None
            or (
                isinstance(self.samples, list)
                and len(self.samples) > 0
                and all(isinstance(s, dict) for s in self.samples)
            ),
            "samples",
            self.samples,
            f"null or a non-empty list of {{{', '.join(SAMPLE_KEYS)}}}",
        )


def _samples(cfg: DictConfig) -> list[dict]:
    if cfg.get("samples"):
        return [dict(s) for s in OmegaConf.to_container(cfg.samples, resolve=True)]
    return [{key: cfg[key] for key in SAMPLE_KEYS}]


def validated_variables() -> list[str]:
    """The scored channels: every validated joint of both legs (rad), then the GRF axes of both
    feet (body weights), named as :meth:`exoplore.rollout.cycles.CycleProfiles.flat` names them."""
    joints = [f"{j}_{side}" for side in ("r", "l") for j in VALIDATED_JOINTS]
    return joints + [f"grf_{axis}_{foot}" for foot in ("right", "left") for axis in VALIDATED_GRF_AXES]


def _scores(sim_mean: np.ndarray, reference, name: str) -> dict[str, float]:
    from exoplore.analysis.metrics import compare

    if reference is None or name not in reference.mean:
        return dict.fromkeys(METRICS, float("nan"))
    try:
        return compare(sim_mean, reference.mean[name])
    except ValueError:  # a constant curve: no range, no correlation
        return dict.fromkeys(METRICS, float("nan"))


def validation_rows(sim: dict[str, np.ndarray], human, target=None) -> list[dict]:
    """One row per :func:`validated_variables` channel in ``sim`` ([C, n] cycles): NRMSE / R /
    NDTW of the mean simulated cycle against ``human`` (``human_*``) and ``target``
    (``target_*``), and of the target against the human data (``target_vs_human_*``: what
    tracking the target perfectly would score); NaN where a reference has no such curve (the
    reference gait has no hip adduction, rotation or GRF)."""
    rows = []
    for name in validated_variables():
        if name in sim:
            mean = np.atleast_2d(sim[name]).mean(axis=0)
            row: dict[str, Any] = {"variable": name}
            for label, ref in (("human", human), ("target", target)):
                row.update({f"{label}_{k}": v for k, v in _scores(mean, ref, name).items()})
            has_target = target is not None and name in target.mean
            ideal = _scores(target.mean[name], human, name) if has_target else dict.fromkeys(METRICS, np.nan)
            row.update({f"target_vs_human_{k}": v for k, v in ideal.items()})
            rows.append(row)
    return rows


def _features_of(curves: dict[str, np.ndarray], side: str, contact_bw: float) -> dict[str, float]:
    from exoplore.analysis.metrics import curve_minimum, stance_percent

    out = dict.fromkeys(("ankle_min_deg", "ankle_min_phase_pct", "stance_pct"), float("nan"))
    ankle, vertical = f"ankle_angle_{side}", f"grf_vertical_{'right' if side == 'r' else 'left'}"
    if ankle in curves:
        value, phase = curve_minimum(np.atleast_2d(curves[ankle]).mean(axis=0))
        out.update(ankle_min_deg=float(np.degrees(value)), ankle_min_phase_pct=phase)
    if vertical in curves:
        out["stance_pct"] = stance_percent(np.atleast_2d(curves[vertical]).mean(axis=0), contact_bw)
    return out


def gait_features(sim: dict[str, np.ndarray], body_mass: float, human=None) -> list[dict]:
    """Per side, of the mean cycle (each side over its own cycle): the ankle minimum (deg) and
    its phase (% of the cycle; the push-off), and stance (% of the cycle with the foot's
    vertical GRF above 20 N), for the simulation and the human data."""
    from exoplore.rollout.cycles import CONTACT_FORCE_N, GRAVITY

    units = {"ankle_min_deg": "deg", "ankle_min_phase_pct": "% of cycle", "stance_pct": "% of cycle"}
    known = human is not None and human.body_mass
    human_bw = CONTACT_FORCE_N / (GRAVITY * human.body_mass) if known else None
    rows = []
    for side in ("r", "l"):
        ours = _features_of(sim, side, CONTACT_FORCE_N / (GRAVITY * body_mass))
        theirs = _features_of(human.mean, side, human_bw) if human_bw else dict.fromkeys(ours, float("nan"))
        rows += [
            {"feature": k, "side": side, "unit": units[k], "sim": ours[k], "human": theirs[k]} for k in ours
        ]
    return rows


def feature_columns(rows: list[dict]) -> dict[str, float]:
    """measures.csv columns of :func:`gait_features` rows: ``<feature>_<side>`` = the sim value."""
    return {f"{r['feature']}_{r['side']}": r["sim"] for r in rows}


def _feature_notes(rows: list[dict]) -> tuple[dict[str, str], str]:
    get = {(r["feature"], r["side"]): r for r in rows}
    notes = {}
    for side in ("r", "l"):
        lo, at = get[("ankle_min_deg", side)], get[("ankle_min_phase_pct", side)]
        notes[f"ankle_angle_{side}"] = (
            f"min {lo['sim']:.1f} deg at {at['sim']:.0f}% (human {lo['human']:.1f} at {at['human']:.0f}%)"
        )
    stance = "; ".join(
        f"stance {side}: {r['sim']:.0f}% (human {r['human']:.0f}%)"
        for side, r in ((s, get[("stance_pct", s)]) for s in ("r", "l"))
    )
    return notes, stance


def sample_curves(result: RolloutResult, i: int) -> dict[str, np.ndarray]:
    """[C, n] curves of sample ``i``'s kept cycles, each side over its own cycles."""
    from exoplore.rollout.cycles import side_profiles

    return side_profiles(result.trajectories[i], result.options.cycle_options())


def write_cycle_figures(
    result: RolloutResult, i: int, out_dir: Path, curves: dict[str, np.ndarray] | None = None, human=None
) -> tuple[dict[str, Path], list[dict]]:
    """Joint angles (deg) and GRF (body weights) against the human data (mean +- sd band) and the
    reference gait (target), their NRMSE / R / NDTW (``validation_<i>.csv``), the gait features
    (``gait_features_<i>.csv``) and the activation heat map over the kept cycles; returns the
    files and the validation rows."""
    from exoplore.analysis.figures import plot_activation_heatmap, plot_cycle_curves
    from exoplore.analysis.references import builtin_cycle_reference, human_cycle_reference
    from exoplore.rollout.cycles import cycle_profiles

    traj = result.trajectories[i]
    options = result.options.cycle_options()
    sim = curves if curves is not None else sample_curves(result, i)
    human = human_cycle_reference(n_points=options.n_points) if human is None else human
    target = builtin_cycle_reference(traj.joint_names, options.n_points, own_strike=True)
    features = gait_features(sim, traj.body_mass, human)
    notes, stance = _feature_notes(features)
    files = {}
    joints = [n for n in validated_variables() if n in traj.joint_names and n in sim]
    if not joints:  # a trajectory without the validated joints: its right-leg channels
        joints = [n for n in traj.joint_names if n.endswith("_r") and not n.startswith(("arm", "elbow"))]
    files["kinematics"] = plot_cycle_curves(
        sim,
        out_dir / f"kinematics_{i}.png",
        reference=human,
        variables=joints or None,
        ylabel="angle (deg)",
        scale=180.0 / np.pi,
        max_cols=len(VALIDATED_JOINTS),
        target=target,
        notes=notes,
        suptitle=f"human: {human.source}; {stance}",
    )["png"]
    rows = validation_rows(sim, human, target)
    files["validation"] = write_rows(out_dir / f"validation_{i}.csv", rows)
    files["features"] = write_rows(out_dir / f"gait_features_{i}.csv", features)
    grf = [n for n in validated_variables() if n.startswith("grf_") and n in sim]
    if grf:
        files["grf"] = plot_cycle_curves(
            sim,
            out_dir / f"grf_{i}.png",
            reference=human,
            variables=grf,
            ylabel="body weights",
            max_cols=len(VALIDATED_GRF_AXES),
            suptitle=stance,
        )["png"]
    prof = cycle_profiles(traj, options)
    files["activations"] = plot_activation_heatmap(
        prof.curves["activations"], traj.muscle_names, out_dir / f"activations_{i}.png"
    )["png"]
    return files, rows


def _json_rows(rows: list[dict]) -> list[dict]:
    """NaN (no such reference curve) as null, so summary.json stays strict JSON."""
    return [{k: None if isinstance(v, float) and np.isnan(v) else v for k, v in r.items()} for r in rows]


def sample_inputs(cfg: DictConfig, samples: list[dict]) -> list[tuple[str, str, Any]]:
    """The (input, key, value) triples of rollout samples: ``kappa`` or ``samples[i].kappa``."""
    from exoplore.rollout.runner import normalize_samples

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
    from exoplore.analysis.references import human_cycle_reference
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
    summary = {
        **summarize(result.measures),
        "generator": str(cfg.generator),
        "warnings": plan.warnings[str(cfg.generator)],
        "files": {},
        "validation": {},
        "gait_features": {},
    }
    unit = cot_unit(str(OmegaConf.select(plan.sim, "mee.name", default="alpha_beta")))
    measures = measures_rows(result, unit)
    human = human_cycle_reference(n_points=result.options.cycle_options().n_points, dataset=cfg.human_data)
    for i, m in enumerate(result.measures):
        if m.valid:
            curves = sample_curves(result, i)
            features = gait_features(curves, result.trajectories[i].body_mass, human)
            measures[i].update(feature_columns(features))
            summary["gait_features"][f"sample_{i}"] = _json_rows(features)
            if cfg.figures:
                files, rows = write_cycle_figures(result, i, out, curves=curves, human=human)
                summary["files"][f"sample_{i}"] = {k: str(p) for k, p in files.items()}
                summary["validation"][f"sample_{i}"] = _json_rows(rows)
    write_rows(out / "measures.csv", measures)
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
    for i, row in enumerate(measures):
        log.info("sample %d: %s", i, closing_line(row, unit))
    return summary


def closing_line(row: dict, unit: str) -> str:
    """One sample's result for a person: speed against the command, CoT with its unit, status."""
    commanded = f"commanded {row['commanded_speed']:.2f} m/s"
    if row["fell"]:
        return f"fell at {row['fall_time']:.1f} s ({commanded})"
    if not row["valid"]:
        return f"{row['status']} ({commanded})"
    return (
        f"{row['speed']:.2f} m/s ({commanded}), CoT {row['cot_per_kg']:.3g} {unit}, "
        f"step {row['step_length']:.2f} m at {row['cadence_spm']:.0f} steps/min, {row['n_cycles']} cycles"
    )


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


def work(cfg: DictConfig, plan: EvalPlan) -> dict[str, Any]:
    """The ``rollout.py`` task's work on :func:`check_rollout`'s plan: the rollouts into the Hydra run dir."""
    record_simulation(cfg, [plan.sim])  # .hydra/config.yaml: the groups simulated, not the defaults
    return run_rollout(cfg, run_dir(), plan=plan)


ConfigStore.instance().store(name="rollout_schema", node=RolloutAppConfig)
