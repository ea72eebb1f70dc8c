"""Rollout analysis: recorded trajectories (and their file format) and gait-cycle measures."""

from exoplore.rollout.cycles import (
    CycleOptions,
    CycleProfiles,
    GaitMeasures,
    Segmentation,
    cycle_profiles,
    gait_measures,
    measure_columns,
    resample_cycles,
    segment_cycles,
    summarize,
)
from exoplore.rollout.trajectory import (
    GRF_AXES,
    SIDES,
    Trajectory,
    TrajectoryFormatError,
    load_trajectory,
    save_trajectory,
)
from exoplore.sim.heel_strikes import HeelStrikeDetector, detect_heel_strikes

__all__ = [
    "GRF_AXES",
    "SIDES",
    "CycleOptions",
    "CycleProfiles",
    "GaitMeasures",
    "HeelStrikeDetector",
    "Segmentation",
    "Trajectory",
    "TrajectoryFormatError",
    "cycle_profiles",
    "detect_heel_strikes",
    "gait_measures",
    "load_trajectory",
    "measure_columns",
    "resample_cycles",
    "save_trajectory",
    "segment_cycles",
    "summarize",
]
