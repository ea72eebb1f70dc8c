"""Atomic, integrity-checked training checkpoints and RNG-state capture.

A checkpoint ``<dir>/ckpt_<step>.pt`` is one file:

    MAGIC (8 bytes) | SHA-256 of the payload (32 bytes) | payload length (8 bytes, little endian) | payload

where the payload is ``torch.save({"step": step, "state": state})``. It is written to a temp
file in the same directory, fsynced and moved into place with ``os.replace`` (atomic on POSIX),
then the directory is fsynced, so a crash leaves either the old set of checkpoints or the new
one plus at most a stray ``.ckpt_*.tmp`` file. :func:`load_latest` verifies length and digest
and falls back to older checkpoints when the newest is truncated or garbage. One writer per
directory is assumed (stray temp files are removed on the next save).
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import random
import re
import struct
from pathlib import Path
from typing import Any

import numpy as np
import torch

from exoplore.atomic import TMP_SUFFIX, atomic_write

log = logging.getLogger(__name__)

MAGIC = b"EXOCKPT1"
_HEADER = struct.Struct("<8s32sQ")
_NAME = re.compile(r"^ckpt_(\d+)\.pt$")
_TMP_PREFIX = ".ckpt_"  # atomic_write temp files: .ckpt_<step>.pt.<pid>.tmp


class CheckpointError(RuntimeError):
    """A checkpoint file that is truncated, corrupted or not a checkpoint."""


def checkpoint_path(path_dir: str | os.PathLike, step: int) -> Path:
    return Path(path_dir) / f"ckpt_{step}.pt"


def list_checkpoints(path_dir: str | os.PathLike) -> list[tuple[int, Path]]:
    """``(step, path)`` of the files named ``ckpt_<step>.pt`` in ``path_dir``, oldest first."""
    path_dir = Path(path_dir)
    if not path_dir.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in path_dir.iterdir() if (m := _NAME.match(p.name)) and p.is_file()]
    return sorted(found)


def save_checkpoint(path_dir: str | os.PathLike, state: dict[str, Any], step: int, keep: int = 3) -> Path:
    """Write ``state`` as ``ckpt_<step>.pt`` atomically; keep the ``keep`` highest steps. Returns the path."""
    if not isinstance(step, int) or step < 0:
        raise ValueError(f"step={step!r} is not allowed; allowed: an integer >= 0")
    if keep < 1:
        raise ValueError(f"keep={keep} is not allowed; allowed: >= 1")
    path_dir = Path(path_dir)
    path_dir.mkdir(parents=True, exist_ok=True)
    for stray in path_dir.glob(f"{_TMP_PREFIX}*{TMP_SUFFIX}"):  # left by a writer killed mid-save
        stray.unlink(missing_ok=True)

    buffer = io.BytesIO()
    torch.save({"step": step, "state": state}, buffer)
    payload = buffer.getvalue()
    header = _HEADER.pack(MAGIC, hashlib.sha256(payload).digest(), len(payload))

    final = atomic_write(checkpoint_path(path_dir, step), lambda f: f.write(header + payload))

    for _, old in list_checkpoints(path_dir)[:-keep]:
        old.unlink(missing_ok=True)
    return final


def read_checkpoint(
    path: str | os.PathLike, map_location: Any = None, weights_only: bool = True
) -> tuple[dict[str, Any], int]:
    """``(state, step)`` of one checkpoint file; raises :class:`CheckpointError` if it fails a check.

    ``weights_only=True`` (torch's safe loader) handles tensors, numbers, strings and
    containers, which is what :func:`capture_rng_state` and ``state_dict()`` produce.
    """
    path = Path(path)
    data = path.read_bytes()
    if len(data) < _HEADER.size:
        raise CheckpointError(f"{path}: {len(data)} bytes, shorter than the {_HEADER.size}-byte header")
    magic, digest, length = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise CheckpointError(f"{path}: not an exoplore checkpoint (magic {magic!r})")
    payload = data[_HEADER.size :]
    if len(payload) != length:
        raise CheckpointError(f"{path}: payload has {len(payload)} bytes, header says {length} (truncated?)")
    if hashlib.sha256(payload).digest() != digest:
        raise CheckpointError(f"{path}: SHA-256 mismatch (corrupted)")
    content = torch.load(io.BytesIO(payload), map_location=map_location, weights_only=weights_only)
    return content["state"], int(content["step"])


def load_latest(
    path_dir: str | os.PathLike, map_location: Any = None, weights_only: bool = True
) -> tuple[dict[str, Any], int] | None:
    """``(state, step)`` of the newest valid checkpoint in ``path_dir``, or None if there is none.

    Invalid files (truncated, corrupted, name/step mismatch) are skipped with a warning naming them.
    """
    found, invalid = scan_checkpoints(path_dir, map_location=map_location, weights_only=weights_only)
    for path, why in invalid:
        log.warning("skipping invalid checkpoint %s: %s", path, why)
    return found


def scan_checkpoints(
    path_dir: str | os.PathLike, map_location: Any = None, weights_only: bool = True
) -> tuple[tuple[dict[str, Any], int] | None, list[tuple[Path, str]]]:
    """The newest valid ``(state, step)`` (or None) and the ``(path, why)`` of the newer invalid
    files skipped on the way: a caller can name the bad files when none is valid."""
    invalid: list[tuple[Path, str]] = []
    for step, path in reversed(list_checkpoints(path_dir)):
        try:
            state, stored_step = read_checkpoint(path, map_location=map_location, weights_only=weights_only)
        except (CheckpointError, OSError) as err:
            invalid.append((path, str(err).removeprefix(f"{path}: ")))
            continue
        if stored_step != step:
            invalid.append((path, f"it holds step {stored_step}"))
            continue
        return (state, step), invalid
    return None, invalid


def capture_rng_state() -> dict[str, Any]:
    """Python ``random``, NumPy global and torch (CPU, and CUDA if present) RNG states.

    Stored as tensors and plain Python values so the safe ``weights_only`` loader reads them.
    """
    np_state = np.random.get_state(legacy=False)  # noqa: NPY002 (the global legacy RNG is what we save)
    state: dict[str, Any] = {
        "python": random.getstate(),
        "numpy": {
            "bit_generator": np_state["bit_generator"],
            "key": torch.from_numpy(np_state["state"]["key"].astype(np.int64)),
            "pos": int(np_state["state"]["pos"]),
            "has_gauss": int(np_state["has_gauss"]),
            "gauss": float(np_state["gauss"]),
        },
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng_state(state: dict[str, Any]) -> None:
    """Inverse of :func:`capture_rng_state`."""
    version, internal, gauss_next = state["python"]
    random.setstate((version, tuple(internal), gauss_next))
    npy = state["numpy"]
    np_state = {
        "bit_generator": npy["bit_generator"],
        "state": {"key": npy["key"].numpy().astype(np.uint32), "pos": npy["pos"]},
        "has_gauss": npy["has_gauss"],
        "gauss": npy["gauss"],
    }
    np.random.set_state(np_state)  # noqa: NPY002
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
