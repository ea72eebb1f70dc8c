"""Checkpoints: roundtrip, pruning, corrupted/partial files, stray temp files, RNG state, kill -9."""

from __future__ import annotations

import logging
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from exoplore.learn.checkpoint import (
    CheckpointError,
    capture_rng_state,
    list_checkpoints,
    load_latest,
    read_checkpoint,
    restore_rng_state,
    save_checkpoint,
)

torch.set_num_threads(1)


def _state(i: int) -> dict:
    return {"iteration": i, "weights": {"w": torch.full((3, 2), float(i))}, "name": "run", "lr": [1e-4, 5e-5]}


def test_roundtrip_and_keep_last_three(tmp_path):
    for step in range(1, 6):
        path = save_checkpoint(tmp_path, _state(step), step=step)
        assert path == tmp_path / f"ckpt_{step}.pt"
    assert [s for s, _ in list_checkpoints(tmp_path)] == [3, 4, 5]
    state, step = load_latest(tmp_path)
    assert step == 5 and state["iteration"] == 5 and state["name"] == "run" and state["lr"] == [1e-4, 5e-5]
    torch.testing.assert_close(state["weights"]["w"], torch.full((3, 2), 5.0))
    assert read_checkpoint(tmp_path / "ckpt_4.pt")[1] == 4


def test_steps_sort_numerically_not_lexically(tmp_path):
    save_checkpoint(tmp_path, _state(9), step=9)
    save_checkpoint(tmp_path, _state(10), step=10)
    assert load_latest(tmp_path)[1] == 10


def test_missing_or_empty_dir_gives_none(tmp_path):
    assert load_latest(tmp_path / "nope") is None
    assert load_latest(tmp_path) is None


@pytest.mark.parametrize("damage", ["truncate", "garbage", "flip_byte", "empty"])
def test_damaged_newest_falls_back_to_previous(tmp_path, caplog, damage):
    save_checkpoint(tmp_path, _state(1), step=1)
    newest = save_checkpoint(tmp_path, _state(2), step=2)
    data = newest.read_bytes()
    if damage == "truncate":
        newest.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        newest.write_bytes(os.urandom(len(data)))
    elif damage == "flip_byte":
        newest.write_bytes(data[:-10] + bytes([data[-10] ^ 0xFF]) + data[-9:])
    else:
        newest.write_bytes(b"")
    with caplog.at_level(logging.WARNING, logger="exoplore.learn.checkpoint"):
        state, step = load_latest(tmp_path)
    assert step == 1 and state["iteration"] == 1
    assert "ckpt_2.pt" in caplog.text
    with pytest.raises(CheckpointError):
        read_checkpoint(newest)


def test_all_damaged_gives_none(tmp_path):
    save_checkpoint(tmp_path, _state(1), step=1).write_bytes(b"junk")
    assert load_latest(tmp_path) is None


def test_file_whose_content_names_another_step_is_skipped(tmp_path, caplog):
    save_checkpoint(tmp_path, _state(1), step=1)
    os.replace(save_checkpoint(tmp_path, _state(2), step=2), tmp_path / "ckpt_7.pt")
    with caplog.at_level(logging.WARNING):
        assert load_latest(tmp_path)[1] == 1
    assert "ckpt_7.pt" in caplog.text and "step 2" in caplog.text


def test_stray_temp_file_is_ignored_and_cleaned(tmp_path):
    save_checkpoint(tmp_path, _state(1), step=1)
    stray = tmp_path / ".ckpt_abc123.tmp"
    stray.write_bytes(b"half a checkpoint")
    (tmp_path / "ckpt_9.pt.part").write_bytes(b"other junk")  # not our name pattern either
    assert load_latest(tmp_path)[1] == 1
    save_checkpoint(tmp_path, _state(2), step=2)
    assert not stray.exists()
    assert load_latest(tmp_path)[1] == 2


def test_bad_arguments_raise(tmp_path):
    with pytest.raises(ValueError, match="step=-1"):
        save_checkpoint(tmp_path, {}, step=-1)
    with pytest.raises(ValueError, match="keep=0"):
        save_checkpoint(tmp_path, {}, step=1, keep=0)


def test_rng_state_roundtrip_through_checkpoint(tmp_path):
    save_checkpoint(tmp_path, {"rng": capture_rng_state()}, step=0)
    expected = [random.random(), float(np.random.rand()), np.random.normal(), torch.rand(4)]  # noqa: NPY002
    state, _ = load_latest(tmp_path)  # safe loader (weights_only) reads the RNG state
    restore_rng_state(state["rng"])
    got = [random.random(), float(np.random.rand()), np.random.normal(), torch.rand(4)]  # noqa: NPY002
    assert got[:3] == expected[:3]
    torch.testing.assert_close(got[3], expected[3], rtol=0, atol=0)


# ---------------------------------------------------------------- kill -9 during training

_TRAIN_SCRIPT = textwrap.dedent("""
    import os, random, sys, time
    import numpy as np, torch
    from exoplore.learn.checkpoint import capture_rng_state, load_latest, restore_rng_state, save_checkpoint

    ckpt_dir, progress, total, size = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    random.seed(0); np.random.seed(0); torch.manual_seed(0)
    loaded = load_latest(ckpt_dir)
    if loaded is None:
        start, w = 0, torch.zeros(size)
    else:
        state, start = loaded
        w = state["w"]
        restore_rng_state(state["rng"])
    for it in range(start + 1, total + 1):
        w = w + torch.randn(size) + float(np.random.rand()) + random.random()  # one "iteration"
        save_checkpoint(ckpt_dir, {"w": w, "iteration": it, "rng": capture_rng_state()}, step=it)
        with open(progress + ".tmp", "w") as f:
            f.write(str(it))
        os.replace(progress + ".tmp", progress)  # written only after the save completed
        time.sleep(0.02)
""")


def _expected_weights(iterations: int, size: int) -> torch.Tensor:
    """The same iterations uninterrupted, from the same seeds, in this process."""
    gen, py, npy = torch.Generator().manual_seed(0), random.Random(0), np.random.RandomState(0)
    w = torch.zeros(size)
    for _ in range(iterations):
        w = w + torch.randn(size, generator=gen) + float(npy.rand()) + py.random()
    return w


def test_kill_9_during_training_then_resume(tmp_path):
    script = tmp_path / "train.py"
    script.write_text(_TRAIN_SCRIPT)
    ckpt_dir, progress = tmp_path / "ckpt", tmp_path / "progress"
    size = 1_000_000  # 4 MB per save, so the kill often lands inside a write
    proc = subprocess.Popen([sys.executable, str(script), str(ckpt_dir), str(progress), "100000", str(size)])
    try:
        deadline = time.monotonic() + 60
        while not (progress.exists() and int(progress.read_text() or 0) >= 3):
            assert proc.poll() is None, "training script died"
            assert time.monotonic() < deadline, "training script made no progress"
            time.sleep(0.005)
        deadline = time.monotonic() + 2  # then kill inside the next save, once its temp file exists
        while time.monotonic() < deadline and not list(ckpt_dir.glob(".ckpt_*.tmp")):
            pass
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    completed = int(progress.read_text())
    killed_mid_write = bool(list(ckpt_dir.glob(".ckpt_*.tmp")))

    state, step = load_latest(ckpt_dir)
    if killed_mid_write:  # the usual case: the interrupted save never reached its rename
        assert step == completed
    else:  # the kill landed after a rename but maybe before the progress file was written
        assert step in (completed, completed + 1)
    assert state["iteration"] == step
    read_checkpoint(ckpt_dir / f"ckpt_{step}.pt")  # valid: raises if not

    total = step + 2
    subprocess.run(
        [sys.executable, str(script), str(ckpt_dir), str(progress), str(total), str(size)],
        check=True,
        timeout=120,
    )
    state, final = load_latest(ckpt_dir)
    assert final == total and state["iteration"] == total
    # resumed with restored RNG: identical to never having been interrupted
    torch.testing.assert_close(state["w"], _expected_weights(total, size), rtol=0, atol=0)
    assert not list(Path(ckpt_dir).glob(".ckpt_*.tmp"))
