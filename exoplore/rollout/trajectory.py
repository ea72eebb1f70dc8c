"""Recorded trajectory of one rollout and its columnar on-disk format.

A :class:`Trajectory` holds what the analysis needs from one deterministic rollout, one
array per recorded signal, all sampled at the same times (the env's control steps):

==================  ==========  ======  ===================================================
field               shape       unit    meaning
==================  ==========  ======  ===================================================
time                [T]         s       sample times, strictly increasing
pelvis_x            [T]         m       pelvis forward (walking-direction) position
metabolic_power     [T]         W       metabolic rate; sample k is the mean rate over
                                        [time[k], time[k+1]) (the last one is not used)
right_contact       [T]         bool    right foot in ground contact (optional)
heel_strikes        [S]         index   right heel-strike sample indices (optional)
joint_angles        [T, J]      rad     joint angles, columns named by ``joint_names``
activations         [T, M]      0..1    muscle activations, columns named by ``muscle_names``
grf                 [T, 3, 2]   N       ground reaction force, axes ``GRF_AXES`` (world x,y,z),
                                        sides ``SIDES``
exo_moment          [T, 2]      N m     exoskeleton hip moment, sides ``SIDES``
exo_power           [T, 2]      W       exoskeleton power on the human (+ assists, - resists)
==================  ==========  ======  ===================================================

Scalars: ``body_mass`` (kg), ``fell`` and ``fall_time`` (s; the trajectory may stop there),
and ``meta``, a JSON-able dict for the run's parameters (step length, cadence, kappa, dt,
seed, checkpoint, ...). At least one of ``right_contact`` / ``heel_strikes`` is required.

On disk (:func:`save_trajectory`) a trajectory is a pair of files with one stem:

* ``<stem>.npz``: one array per field above that is present (``numpy.savez_compressed``,
  read with ``allow_pickle=False``);
* ``<stem>.json``: ``{"format": "exoplore.trajectory", "version": 1, "npz": "<stem>.npz",
  "n_samples": T, "body_mass", "fell", "fall_time", "joint_names", "muscle_names",
  "grf_axes", "sides", "units", "arrays": {name: {"shape", "dtype", "sha256"}}, "meta"}``.

:func:`load_trajectory` checks the format tag and version, that the npz holds exactly the
arrays listed with their shapes, dtypes and SHA-256 digests (so a truncated or swapped npz is
caught), and then the same consistency rules as the constructor; every failure raises
:class:`TrajectoryFormatError` naming the file and what is wrong.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "exoplore.trajectory"
VERSION = 1
GRF_AXES = ("anterior_posterior", "medial_lateral", "vertical")  # world x, y, z (MuJoCo z-up)
SIDES = ("right", "left")
UNITS = {
    "time": "s",
    "pelvis_x": "m",
    "metabolic_power": "W",
    "right_contact": "bool",
    "heel_strikes": "sample index",
    "joint_angles": "rad",
    "activations": "1",
    "grf": "N",
    "exo_moment": "N m",
    "exo_power": "W",
    "body_mass": "kg",
    "fall_time": "s",
}
# field -> (dtype, trailing shape; None = free width checked against a names list)
_ARRAYS: dict[str, tuple[str, tuple | None]] = {
    "time": ("float64", ()),
    "pelvis_x": ("float64", ()),
    "metabolic_power": ("float64", ()),
    "right_contact": ("bool", ()),
    "joint_angles": ("float64", None),
    "activations": ("float64", None),
    "grf": ("float64", (3, 2)),
    "exo_moment": ("float64", (2,)),
    "exo_power": ("float64", (2,)),
}


class TrajectoryFormatError(ValueError):
    """A trajectory (in memory or on disk) that breaks the documented format."""


@dataclass
class Trajectory:
    """One recorded rollout; see the module docstring for fields and units."""

    time: np.ndarray
    pelvis_x: np.ndarray
    metabolic_power: np.ndarray
    body_mass: float
    right_contact: np.ndarray | None = None
    heel_strikes: np.ndarray | None = None
    joint_angles: np.ndarray | None = None
    joint_names: list[str] = field(default_factory=list)
    activations: np.ndarray | None = None
    muscle_names: list[str] = field(default_factory=list)
    grf: np.ndarray | None = None
    exo_moment: np.ndarray | None = None
    exo_power: np.ndarray | None = None
    fell: bool = False
    fall_time: float | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, (dtype, _) in _ARRAYS.items():
            value = getattr(self, name)
            if value is not None:
                setattr(self, name, np.asarray(value, dtype=dtype))
        if self.heel_strikes is not None:
            self.heel_strikes = np.asarray(self.heel_strikes, dtype=np.int64).reshape(-1)
        self.joint_names = [str(n) for n in self.joint_names]
        self.muscle_names = [str(n) for n in self.muscle_names]
        self.body_mass = float(self.body_mass)
        self.fell = bool(self.fell)
        self.fall_time = None if self.fall_time is None else float(self.fall_time)
        self._validate()

    @property
    def n_samples(self) -> int:
        return int(self.time.shape[0])

    def _validate(self) -> None:
        t = self.time
        _require(t.ndim == 1 and t.shape[0] >= 2, f"time must be 1-D with >= 2 samples, got shape {t.shape}")
        _require(bool(np.all(np.isfinite(t))), "time has non-finite values")
        _require(bool(np.all(np.diff(t) > 0)), "time must be strictly increasing")
        n = t.shape[0]
        for name, (_, trailing) in _ARRAYS.items():
            value = getattr(self, name)
            if value is None:
                continue
            _require(
                value.ndim >= 1 and value.shape[0] == n,
                f"{name} has {value.shape[0] if value.ndim else 0} samples, time has {n}",
            )
            if trailing is not None:
                want = "[" + ", ".join(["T", *map(str, trailing)]) + "]"
                _require(value.shape[1:] == trailing, f"{name} must have shape {want}, got {value.shape}")
            if value.dtype != np.bool_:
                _require(bool(np.all(np.isfinite(value))), f"{name} has non-finite values")
        for arr, names, what in (
            (self.joint_angles, self.joint_names, "joint"),
            (self.activations, self.muscle_names, "muscle"),
        ):
            if arr is not None:
                _require(arr.ndim == 2, f"{what} array must be [T, n_{what}s], got shape {arr.shape}")
                _require(
                    len(names) == arr.shape[1], f"{len(names)} {what}_names for {arr.shape[1]} {what} columns"
                )
        _require(
            np.isfinite(self.body_mass) and self.body_mass > 0,
            f"body_mass must be > 0 kg, got {self.body_mass}",
        )
        _require(
            self.right_contact is not None or self.heel_strikes is not None,
            "need right_contact or heel_strikes to segment gait cycles",
        )
        if self.heel_strikes is not None:
            hs = self.heel_strikes
            _require(bool(np.all((hs >= 0) & (hs < n))), f"heel_strikes must be sample indices in [0, {n})")
            _require(bool(np.all(np.diff(hs) > 0)), "heel_strikes must be strictly increasing")
        if self.fall_time is not None:
            _require(self.fell, f"fall_time={self.fall_time} given but fell is False")
            _require(np.isfinite(self.fall_time), "fall_time must be finite")
        try:
            json.dumps(self.meta)
        except TypeError as err:
            raise TrajectoryFormatError(f"meta must be JSON-serialisable: {err}") from None


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise TrajectoryFormatError(message)


def _stem(path: str | os.PathLike) -> Path:
    p = Path(path)
    return p.with_suffix("") if p.suffix in (".npz", ".json") else p


def _digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def save_trajectory(traj: Trajectory, path: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``<stem>.npz`` and ``<stem>.json`` (``path`` with or without a suffix)."""
    stem = _stem(path)
    stem.parent.mkdir(parents=True, exist_ok=True)
    names = [*_ARRAYS, "heel_strikes"]
    arrays = {n: getattr(traj, n) for n in names if getattr(traj, n) is not None}
    npz_path, json_path = stem.with_suffix(".npz"), stem.with_suffix(".json")
    np.savez_compressed(npz_path, **arrays)
    header = {
        "format": FORMAT,
        "version": VERSION,
        "npz": npz_path.name,
        "n_samples": traj.n_samples,
        "body_mass": traj.body_mass,
        "fell": traj.fell,
        "fall_time": traj.fall_time,
        "joint_names": traj.joint_names,
        "muscle_names": traj.muscle_names,
        "grf_axes": list(GRF_AXES),
        "sides": list(SIDES),
        "units": UNITS,
        "arrays": {
            n: {"shape": list(a.shape), "dtype": str(a.dtype), "sha256": _digest(a)}
            for n, a in arrays.items()
        },
        "meta": traj.meta,
    }
    tmp = json_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(header, indent=1))
    os.replace(tmp, json_path)  # the header appears only once the arrays are complete
    return npz_path, json_path


def load_trajectory(path: str | os.PathLike) -> Trajectory:
    """Read a trajectory written by :func:`save_trajectory`, checking it against its header."""
    stem = _stem(path)
    json_path = stem.with_suffix(".json")
    where = str(json_path)
    if not json_path.is_file():
        raise TrajectoryFormatError(f"{where}: metadata file not found")
    try:
        header = json.loads(json_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise TrajectoryFormatError(f"{where}: not valid JSON ({err})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        tag = header.get("format") if isinstance(header, dict) else None
        raise TrajectoryFormatError(f"{where}: format tag is {tag!r}, expected {FORMAT!r}")
    if header.get("version") != VERSION:
        raise TrajectoryFormatError(
            f"{where}: version {header.get('version')!r} not supported (reader: {VERSION})"
        )
    for key in ("npz", "n_samples", "body_mass", "fell", "arrays"):
        if key not in header:
            raise TrajectoryFormatError(f"{where}: missing key {key!r}")
    npz_path = json_path.parent / header["npz"]
    if not npz_path.is_file():
        raise TrajectoryFormatError(f"{where}: array file {npz_path} not found")
    manifest: dict = header["arrays"]
    try:
        with np.load(npz_path, allow_pickle=False) as npz:
            stored = set(npz.files)
            if stored != set(manifest):
                raise TrajectoryFormatError(
                    f"{npz_path}: arrays {sorted(stored)} do not match the header's {sorted(manifest)}"
                )
            arrays = {name: npz[name] for name in manifest}
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError) as err:
        if isinstance(err, TrajectoryFormatError):
            raise
        raise TrajectoryFormatError(f"{npz_path}: unreadable or corrupted npz ({err})") from None
    for name, spec in manifest.items():
        a = arrays[name]
        if list(a.shape) != list(spec["shape"]) or str(a.dtype) != spec["dtype"]:
            raise TrajectoryFormatError(
                f"{npz_path}: array {name!r} is {a.dtype}{list(a.shape)}, "
                f"header says {spec['dtype']}{spec['shape']}"
            )
        if _digest(a) != spec["sha256"]:
            raise TrajectoryFormatError(
                f"{npz_path}: array {name!r} does not match its SHA-256 in {where} "
                "(corrupted or from another run)"
            )
    if arrays.get("time") is None or arrays["time"].shape[0] != header["n_samples"]:
        raise TrajectoryFormatError(f"{where}: n_samples={header['n_samples']} does not match the time array")
    known = set(_ARRAYS) | {"heel_strikes"}
    unknown = set(arrays) - known
    if unknown:
        raise TrajectoryFormatError(f"{npz_path}: unknown arrays {sorted(unknown)}; known: {sorted(known)}")
    try:
        return Trajectory(
            body_mass=header["body_mass"],
            fell=header["fell"],
            fall_time=header.get("fall_time"),
            joint_names=header.get("joint_names", []),
            muscle_names=header.get("muscle_names", []),
            meta=header.get("meta", {}),
            **arrays,
        )
    except TrajectoryFormatError as err:
        raise TrajectoryFormatError(f"{where}: {err}") from None
    except TypeError as err:
        raise TrajectoryFormatError(f"{where}: missing required arrays ({err})") from None
