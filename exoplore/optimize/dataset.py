"""CoT dataset on disk: a manifest plus shards, written atomically and resumable.

Layout of a dataset directory (written by ``sample.py``, read by ``optimize.py``)::

    manifest.json                   {"format": "exoplore-cot-v1", "n_samples", "method", "seed", "bounds"
                                    [, "warnings"]}: warnings of an allowed extrapolation beyond
                                    the generator's training ranges (sample.py, exoplore/rollout/ranges.py)
    shard-000000000-000000999.npz   arrays of equal length: index (int64), one per input of
                                    "bounds" (stride_ratio, cadence_ratio, kappa [Nm], delay [s]
                                    [, severity]), speed (m/s), cot (J/(kg m)); float64
    status-000000000-000000999.npz  sample.py's reason / measured speed / cycle CV per sample
                                    (:func:`write_status`, :func:`read_status`; optional)

Sample ``i`` is row ``i`` of the design that the manifest regenerates (LHS with its seed), so
"which samples are done" is the union of the shards' ``index`` arrays and a killed run resumes
by simulating only :func:`missing_indices`. A shard is first written to a hidden ``*.tmp`` file
and renamed with ``os.replace``, so a kill leaves either a whole shard or a stray ``.tmp`` file
that the loader ignores and the writer removes. A rollout that failed (a fall) is written with
``cot = NaN``: it counts as done, and the loader drops it and says how many it dropped.

A manifest is data from a file: its fields must be plain values of their type and ``method`` a
registered sampling method, named, so reading one imports and calls nothing else
(:meth:`DatasetSpec.from_json`). A shard is checked against it on loading (:func:`read_shard`):
one that cannot be read (cut short), whose indices lie outside ``[0, n_samples)`` (a manifest
that does not belong to its shards), whose inputs are not the design's rows or whose values
overflow the surrogate's float32 is refused, naming the file, rather than fitted.
"""

from __future__ import annotations

import json
import logging
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from exoplore.atomic import TMP_SUFFIX, atomic_write
from exoplore.optimize.lhs import DEFAULT_BOUNDS, SAMPLING_METHODS, Box, sample_box
from exoplore.optimize.speed import target_speed
from exoplore.registry import check_plain

log = logging.getLogger(__name__)

FORMAT = "exoplore-cot-v1"
MANIFEST = "manifest.json"
SHARD_GLOB = "shard-*.npz"
INDEX, SPEED, COT = "index", "speed", "cot"


@dataclass
class DatasetSpec:
    """What a dataset samples: ``n_samples`` points of ``bounds`` by ``method`` with ``seed``."""

    n_samples: int
    bounds: dict[str, list[float]] = field(
        default_factory=lambda: {k: list(v) for k, v in DEFAULT_BOUNDS.items()}
    )
    method: str = "lhs"
    seed: int = 42
    warnings: list[str] = field(default_factory=list)  # e.g. sampled beyond the training ranges

    def __post_init__(self) -> None:
        self.bounds = Box.from_mapping(self.bounds).to_dict()  # validates, normalises to floats
        self.n_samples = int(self.n_samples)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(self.bounds)

    def design(self) -> np.ndarray:
        """The full ``(n_samples, d)`` design, regenerated bit-for-bit from the seed."""
        x = sample_box(self.bounds, self.n_samples, self.method, self.seed)
        if len(x) != self.n_samples:
            raise ValueError(f"method {self.method!r} gave {len(x)} samples, manifest says {self.n_samples}")
        return x

    def design_json(self) -> dict:
        """What defines the samples (a resume must match it); the warnings are only notes."""
        return {
            "format": FORMAT,
            "n_samples": self.n_samples,
            "method": self.method,
            "seed": self.seed,
            "bounds": self.bounds,
        }

    def to_json(self) -> dict:
        return {**self.design_json(), **({"warnings": list(self.warnings)} if self.warnings else {})}

    @classmethod
    def from_json(cls, data: Mapping, source: str = "the manifest") -> DatasetSpec:
        """The spec a manifest holds; a ValueError naming ``source`` for any field that is not
        a plain value of its type (module docstring)."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{source} holds a {type(data).__name__}; allowed: a JSON object")
        if data.get("format") != FORMAT:
            raise ValueError(
                f"{source}: manifest format {data.get('format')!r} is not supported; expected {FORMAT!r}"
            )
        check_plain(data, source)
        _check_manifest_fields(data, source)
        return cls(
            n_samples=data["n_samples"],
            bounds=dict(data["bounds"]),
            method=data["method"],
            seed=data["seed"],
            warnings=list(data.get("warnings", [])),
        )


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_manifest_fields(data: Mapping, source: str) -> None:
    """Each field of a manifest against its type, naming the field and what is allowed."""
    bounds = data.get("bounds")
    pairs = bounds.values() if isinstance(bounds, Mapping) else ()
    notes = data.get("warnings", [])
    fields = {
        "n_samples": (_is_int(data.get("n_samples")) and data["n_samples"] >= 1, "an integer >= 1"),
        "method": (
            isinstance(data.get("method"), str) and data["method"] in SAMPLING_METHODS,
            f"one of {', '.join(SAMPLING_METHODS.names())}",
        ),
        "seed": (_is_int(data.get("seed")) and data["seed"] >= 0, "an integer >= 0"),
        "bounds": (
            isinstance(bounds, Mapping)
            and all(isinstance(p, list) and len(p) == 2 and all(map(_is_number, p)) for p in pairs),
            "a mapping of name -> [low, high] numbers",
        ),
        "warnings": (
            isinstance(notes, list) and all(isinstance(w, str) for w in notes),
            "a list of strings",
        ),
    }
    for key, (ok, allowed) in fields.items():
        if not ok:
            raise ValueError(f"{source}: {key}={data.get(key)!r} is not allowed; allowed: {allowed}")


def read_manifest(shard_dir: str | Path) -> DatasetSpec:
    path = Path(shard_dir) / MANIFEST
    if not path.is_file():
        raise FileNotFoundError(f"no {MANIFEST} in {shard_dir}; is this a dataset written by sample.py?")
    try:
        data = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as err:  # JSONDecodeError is a ValueError
        raise ValueError(f"{path} is not a dataset manifest (not JSON: {err})") from None
    return DatasetSpec.from_json(data, str(path))


def check_same_dataset(shard_dir: str | Path, spec: DatasetSpec) -> DatasetSpec | None:
    """The existing manifest of ``shard_dir`` (None if there is none) if it matches ``spec``; a
    ValueError naming the differences otherwise. Reads only, so apps call it before any work."""
    shard_dir = Path(shard_dir)
    if not (shard_dir / MANIFEST).exists():
        return None
    old = read_manifest(shard_dir)
    if old.design_json() != spec.design_json():
        new_json, old_json = spec.design_json(), old.design_json()
        diff = {k: (old_json[k], v) for k, v in new_json.items() if old_json[k] != v}
        raise ValueError(
            f"{shard_dir} holds a different dataset; (existing, requested) differ in {diff}. "
            "Use a new directory or the same settings to resume."
        )
    return old


def init_dataset(shard_dir: str | Path, spec: DatasetSpec) -> DatasetSpec:
    """Create the directory and manifest, or check that an existing manifest matches ``spec``."""
    shard_dir = Path(shard_dir)
    shard_dir.mkdir(parents=True, exist_ok=True)
    old = check_same_dataset(shard_dir, spec)
    if old is not None:
        return old
    text = json.dumps(spec.to_json(), indent=2).encode()
    atomic_write(shard_dir / MANIFEST, lambda f: f.write(text))
    return spec


def remove_stale_tmp(shard_dir: str | Path) -> list[Path]:
    """Delete temp files a killed writer left behind; returns what it removed (and logs it)."""
    stale = sorted(Path(shard_dir).glob(f".*{TMP_SUFFIX}"))
    for path in stale:
        path.unlink()
    if stale:
        log.warning("removed %d unfinished shard file(s) left by a killed run in %s", len(stale), shard_dir)
    return stale


def shard_paths(shard_dir: str | Path) -> list[Path]:
    return sorted(Path(shard_dir).glob(SHARD_GLOB))


def done_indices(shard_dir: str | Path) -> np.ndarray:
    """Sorted unique sample indices present in complete shards (temp files never count)."""
    parts = []
    for path in shard_paths(shard_dir):
        try:
            with np.load(path) as shard:
                parts.append(shard[INDEX])
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as err:
            why = str(err).splitlines()[0] if str(err) else ""
            raise ValueError(
                f"{path} is not a readable shard ({type(err).__name__}: {why}); remove it and resume "
                "to simulate its samples again"
            ) from None
    return np.unique(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)


def missing_indices(shard_dir: str | Path, n_samples: int) -> np.ndarray:
    """Indices in ``[0, n_samples)`` still to simulate, so a resumed run ends with exactly N samples."""
    shard_dir = Path(shard_dir)
    if (shard_dir / MANIFEST).exists() and read_manifest(shard_dir).n_samples != n_samples:
        raise ValueError(
            f"n_samples={n_samples} does not match the manifest of {shard_dir} "
            f"(n_samples={read_manifest(shard_dir).n_samples})"
        )
    done = done_indices(shard_dir) if shard_dir.exists() else np.zeros(0, dtype=np.int64)
    if done.size and (done[0] < 0 or done[-1] >= n_samples):
        raise ValueError(f"{shard_dir} holds sample indices outside [0, {n_samples}): {done[0]}..{done[-1]}")
    return np.setdiff1d(np.arange(n_samples), done)


def write_shard(
    shard_dir: str | Path,
    index: Sequence[int],
    columns: Mapping[str, Sequence[float]],
    spec: DatasetSpec | None = None,
    design: np.ndarray | None = None,
) -> Path:
    """Atomically write one shard of simulated samples.

    ``columns`` holds every input of the manifest and ``cot``; ``speed`` defaults to the target
    speed of the (stride_ratio, cadence_ratio) pair (pass the measured speed when there is one).
    Inputs are checked against the design rows ``index`` so a shard cannot land in the wrong run.
    """
    shard_dir = Path(shard_dir)
    spec = spec or read_manifest(shard_dir)
    index = np.asarray(index)
    if index.ndim != 1 or index.size == 0 or not np.issubdtype(index.dtype, np.integer):
        raise ValueError(f"index={index!r} is not allowed; need a non-empty 1-D integer array")
    if np.unique(index).size != index.size or index.min() < 0 or index.max() >= spec.n_samples:
        raise ValueError(
            f"index must be unique and in [0, {spec.n_samples}); got {index.min()}..{index.max()}"
            f" with {index.size - np.unique(index).size} repeats"
        )
    needed = [*spec.input_names, COT]
    absent = [k for k in needed if k not in columns]
    if absent:
        raise KeyError(f"shard columns miss {absent}; need {needed} (+ optional {SPEED!r})")
    arrays = {INDEX: index.astype(np.int64)}
    for name in [*needed, *([SPEED] if SPEED in columns else [])]:
        arrays[name] = np.asarray(columns[name], dtype=np.float64).reshape(-1)
        if arrays[name].shape != index.shape:
            raise ValueError(f"column {name!r} has {arrays[name].size} values for {index.size} indices")
    if SPEED not in arrays and {"stride_ratio", "cadence_ratio"} <= set(arrays):
        arrays[SPEED] = target_speed(arrays["stride_ratio"], arrays["cadence_ratio"])
    design = spec.design() if design is None else design
    given = np.stack([arrays[n] for n in spec.input_names], axis=1)
    if not np.allclose(given, design[index], rtol=1e-6, atol=1e-9):
        raise ValueError(
            "shard inputs differ from the manifest's design at those indices; "
            "was it simulated from a different design (seed, bounds, n_samples)?"
        )
    path = shard_dir / f"shard-{index.min():09d}-{index.max():09d}.npz"
    atomic_write(path, lambda f: np.savez(f, **arrays))
    return path


class CoTShardWriter:
    """Resumable writer for ``sample.py``: ``for chunk in split(writer.missing()): writer.write(...)``."""

    def __init__(self, shard_dir: str | Path, spec: DatasetSpec) -> None:
        self.shard_dir = Path(shard_dir)
        self.spec = init_dataset(self.shard_dir, spec)
        remove_stale_tmp(self.shard_dir)
        self.design = self.spec.design()

    def missing(self) -> np.ndarray:
        return missing_indices(self.shard_dir, self.spec.n_samples)

    def inputs(self, index: Sequence[int]) -> dict[str, np.ndarray]:
        """The design's parameter values for ``index``, by name (what the rollout needs)."""
        rows = self.design[np.asarray(index)]
        return {name: rows[:, j] for j, name in enumerate(self.spec.input_names)}

    def write(self, index: Sequence[int], columns: Mapping[str, Sequence[float]]) -> Path:
        return write_shard(self.shard_dir, index, columns, self.spec, self.design)


@dataclass
class CoTDataset:
    """Loaded, cleaned samples: ``columns`` maps index/inputs/speed/cot to equal-length arrays."""

    input_names: tuple[str, ...]
    columns: dict[str, np.ndarray]
    spec: DatasetSpec
    n_missing: int = 0
    n_nan_dropped: int = 0
    n_duplicates: int = 0
    dropped_index: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # the NaN rows'

    def __len__(self) -> int:
        return int(self.columns[COT].size)

    def inputs(self) -> np.ndarray:
        return np.stack([self.columns[n] for n in self.input_names], axis=1)

    @property
    def cot(self) -> np.ndarray:
        return self.columns[COT]

    @property
    def speed(self) -> np.ndarray:
        return self.columns[SPEED]

    def first(self, n: int) -> CoTDataset:
        """The rows of design samples ``0 .. n-1`` only: a smaller dataset from the same design
        (of an LHS design, a random subset, not itself a Latin hypercube; of a grid, a slab)."""
        if not 1 <= n <= self.spec.n_samples:
            raise ValueError(
                f"first={n!r} is not allowed; allowed: 1 .. {self.spec.n_samples} (the design's size)"
            )
        keep = self.columns[INDEX] < n
        n_dropped = int((self.dropped_index < n).sum())
        return replace(
            self,
            columns={k: v[keep] for k, v in self.columns.items()},
            n_nan_dropped=n_dropped,  # the counts of the subset, not of the whole dataset
            n_missing=n - int(keep.sum()) - n_dropped,
            dropped_index=self.dropped_index[self.dropped_index < n],
        )

    @property
    def typical_cot(self) -> float:
        """The median CoT: the unit of the optimiser's CoT term (``SpeedSweepObjective(cot_scale=)``)."""
        return float(np.median(self.cot))


def concat_npz(paths: Sequence[Path]) -> dict[str, np.ndarray]:
    """Column-wise concatenation of the arrays of several ``.npz`` files (shards, status files)."""
    parts: dict[str, list[np.ndarray]] = {}
    for path in paths:
        with np.load(path) as f:
            for key in f.files:
                parts.setdefault(key, []).append(f[key])
    return {k: np.concatenate(v) for k, v in parts.items()}


FLOAT32_MAX = float(np.finfo(np.float32).max)  # the surrogate fits in float32


def read_shard(path: Path, spec: DatasetSpec, design: np.ndarray) -> dict[str, np.ndarray]:
    """The columns of one shard, checked against the manifest's ``spec`` and its ``design``
    (module docstring); a ValueError naming the shard otherwise."""
    fix = "; allowed: the shards sample.py writes for this manifest (remove it and resume to redo them)"
    try:
        with np.load(path) as f:
            cols = {k: f[k] for k in f.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as err:
        why = str(err).splitlines()[0] if str(err) else ""
        raise ValueError(f"{path} is not a readable shard ({type(err).__name__}: {why}){fix}") from None
    needed = [INDEX, *spec.input_names, COT]
    absent = [k for k in needed if k not in cols]
    if absent:
        raise ValueError(f"{path} lacks the columns {absent}{fix}")
    index = cols[INDEX]
    if index.ndim != 1 or not np.issubdtype(index.dtype, np.integer):
        raise ValueError(f"{path}: index is not a 1-D integer array{fix}")
    if any(cols[k].shape != index.shape for k in cols):
        raise ValueError(f"{path}: its columns differ in length{fix}")
    if index.size and (index.min() < 0 or index.max() >= spec.n_samples):
        raise ValueError(
            f"{path} holds sample indices {index.min()}..{index.max()}, outside the manifest's "
            f"[0, {spec.n_samples}) (n_samples={spec.n_samples}){fix}"
        )
    given = np.stack([cols[n].astype(np.float64) for n in spec.input_names], axis=1)
    off = ~np.isclose(given, design[index], rtol=1e-6, atol=1e-9)
    if off.any():
        row, col = (int(v[0]) for v in np.nonzero(off))
        raise ValueError(
            f"{path}: sample {int(index[row])} has {spec.input_names[col]}={float(given[row, col])!r}, "
            f"not the design's {float(design[index[row], col])!r}{fix}"
        )
    for name in (k for k in cols if k != INDEX):
        values = cols[name].astype(np.float64)
        huge = np.isfinite(values) & (np.abs(values) > FLOAT32_MAX)
        if huge.any():
            i = int(np.flatnonzero(huge)[0])
            raise ValueError(
                f"{path}: sample {int(index[i])} has {name}={float(values[i])!r}; allowed: finite "
                f"values within +-{FLOAT32_MAX:.3g} (NaN for a failed rollout)"
            )
    return cols


def load_dataset(shard_dir: str | Path) -> CoTDataset:
    """Read every complete shard (:func:`read_shard`); report (log a warning) and drop NaN/inf
    rows (failed rollouts) and duplicates."""
    shard_dir = Path(shard_dir)
    spec = read_manifest(shard_dir)
    paths = shard_paths(shard_dir)
    if not paths:
        raise FileNotFoundError(f"{shard_dir} has a manifest but no {SHARD_GLOB} files yet")
    design = spec.design()
    parts = [read_shard(p, spec, design) for p in paths]
    for path, part in zip(paths, parts, strict=True):
        if set(part) != set(parts[0]):
            raise ValueError(f"{path} has the columns {sorted(part)}, {paths[0]} has {sorted(parts[0])}")
    cols = {k: np.concatenate([part[k] for part in parts]) for k in parts[0]}
    order = np.argsort(cols[INDEX], kind="stable")
    cols = {k: v[order] for k, v in cols.items()}
    first = np.concatenate([[True], np.diff(cols[INDEX]) != 0])  # overlapping shards: keep one copy
    n_dup = int((~first).sum())
    if n_dup:
        log.warning("dropped %d duplicate sample(s) found in overlapping shards of %s", n_dup, shard_dir)
    cols = {k: v[first] for k, v in cols.items()}
    value_names = [k for k in cols if k != INDEX]
    bad = ~np.all(np.isfinite(np.stack([cols[k] for k in value_names], axis=1)), axis=1)
    n_bad = int(bad.sum())
    if n_bad:
        per_col = {
            k: int((~np.isfinite(cols[k])).sum()) for k in value_names if not np.isfinite(cols[k]).all()
        }
        log.warning(
            "dropped %d of %d sample(s) with NaN/inf values (failed rollouts?) in %s; per column: %s",
            n_bad,
            bad.size,
            shard_dir,
            per_col,
        )
    dropped_index = cols[INDEX][bad]
    cols = {k: v[~bad] for k, v in cols.items()}
    n_missing = spec.n_samples - int(first.sum())
    if n_missing:
        log.warning(
            "%s is incomplete: %d of %d requested samples not simulated yet",
            shard_dir,
            n_missing,
            spec.n_samples,
        )
    return CoTDataset(spec.input_names, cols, spec, n_missing, n_bad, n_dup, dropped_index)


STATUS_GLOB = "status-*.npz"


def write_status(dataset_dir: Path, index: np.ndarray, status: Mapping[str, np.ndarray]) -> Path:
    """sample.py's per-sample status columns (why a CoT is NaN, per-cycle CV) of one batch."""
    path = Path(dataset_dir) / f"status-{index.min():09d}-{index.max():09d}.npz"
    atomic_write(path, lambda f: np.savez(f, index=np.asarray(index, dtype=np.int64), **status))
    return path


def read_status(dataset_dir: str | Path) -> dict[str, np.ndarray] | None:
    """Per-sample status columns (sorted by index) of the *completed* samples; None if there are none."""
    dataset_dir = Path(dataset_dir)
    paths = sorted(dataset_dir.glob(STATUS_GLOB))
    if not paths:
        return None
    cols = concat_npz(paths)
    idx, first = np.unique(cols["index"], return_index=True)  # a re-simulated batch: one copy
    keep = first[np.isin(idx, done_indices(dataset_dir))]  # its shard must have landed
    return {k: v[keep] for k, v in cols.items()}


def failure_counts(dataset_dir: str | Path) -> dict[str, int]:
    """Failed samples by reason (fall, unstable, ...) from sample.py's status files; {} without them."""
    status = read_status(dataset_dir)
    if status is None:
        return {}
    names, counts = np.unique(status["reason"], return_counts=True)
    return {str(n): int(c) for n, c in zip(names, counts, strict=True) if str(n) != "ok"}


def require_valid(
    data: CoTDataset, dataset_dir: str | Path, need: int, key: str = "dataset.path"
) -> CoTDataset:
    """``data`` when it has ``need`` valid samples; else a ValueError that says why the others
    failed (a fit on nothing would end in a ZeroDivisionError, an hour later on a bigger one)."""
    if len(data) >= need:
        return data
    reasons = failure_counts(dataset_dir)
    why = ", ".join(f"{r}: {c}" for r, c in reasons.items()) if reasons else "NaN/inf CoT"
    missing = f", {data.n_missing} not simulated yet" if data.n_missing else ""
    raise ValueError(
        f"{key}={str(dataset_dir)!r}: {len(data)} valid samples (need >= {need}): "
        f"{data.n_nan_dropped} failed ({why}){missing}"
    )
