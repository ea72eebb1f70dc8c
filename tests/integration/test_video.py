"""Offscreen rendering of the human model to MP4 / GIF (needs an EGL or OSMesa GL backend)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exoplore.analysis.video import frame_indices

ROOT = Path(__file__).resolve().parents[2]

# Runs in a fresh interpreter: MuJoCo fixes its GL backend at import, and other test modules
# may have imported it already without MUJOCO_GL.
SCRIPT = r"""
import json, sys
import numpy as np
import imageio.v3 as iio
from exoplore.config import ExoConfig, ModelConfig
from exoplore.sim.model import build_model
from exoplore.analysis.video import render_rollout

human = build_model(ModelConfig(), ExoConfig())
q0 = human.standing_qpos
qpos = np.repeat(q0[None], 4, axis=0)
qpos[:, 0] += np.array([0.0, 0.3, 0.6, 0.9])  # walk the root forward
qpos[2:, 7:] += 0.3                            # and bend the joints in the last frames
times = np.array([0.0, 0.1, 0.2, 0.3])
out = {}
for ext in ("gif", "mp4"):
    p = render_rollout(human.model, qpos, times, sys.argv[1] + "." + ext, fps=10, width=64, height=48)
    frames = iio.imread(p).astype(float)
    corner = frames[:, :1, :1, :]
    out[ext] = {"shape": list(frames.shape), "std": float(frames.std()),
                "off_background": float(np.abs(frames - corner).mean()),
                "frame_diff": float(np.abs(frames[0] - frames[-1]).mean())}
print(json.dumps(out))
"""


def _gl_backend() -> str | None:
    """An offscreen backend that can make a MuJoCo context here, or None."""
    probe = (
        "import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); "
        "r = mujoco.Renderer(m, 16, 16); r.render()"
    )
    for backend in ("egl", "osmesa"):
        env = {**os.environ, "MUJOCO_GL": backend}
        run = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, timeout=60)
        if run.returncode == 0:
            return backend
    return None


def test_frame_indices_resample_to_fps():
    t = np.arange(11) * 0.02  # 0 .. 0.2 s at 50 Hz
    np.testing.assert_array_equal(frame_indices(t, fps=20), [0, 2, 5, 7, 10])  # 0, .05, .10, .15, .20 s
    np.testing.assert_array_equal(frame_indices(t, fps=10, max_seconds=0.1), [0, 5])
    with pytest.raises(ValueError, match="strictly increasing"):
        frame_indices(np.array([0.0, 0.0]), fps=10)


def test_render_rollout_writes_non_blank_videos(tmp_path):
    backend = _gl_backend()
    if backend is None:
        pytest.skip(
            "no offscreen OpenGL backend: install libegl1 libegl-mesa0 libgl1-mesa-dri "
            "(MUJOCO_GL=egl) "
            "or libosmesa6 (MUJOCO_GL=osmesa)"
        )
    env = {**os.environ, "MUJOCO_GL": backend, "PYTHONPATH": str(ROOT)}
    run = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path / "clip")],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    stats = json.loads(run.stdout.strip().splitlines()[-1])
    for ext in ("gif", "mp4"):
        s = stats[ext]
        assert s["shape"] == [4, 48, 64, 3], ext  # frames at 0, .1, .2, .3 s
        assert s["std"] > 5.0 and s["off_background"] > 5.0, (ext, s)  # not blank, not one solid colour
        assert s["frame_diff"] > 1.0, (ext, s)  # the replayed states differ between frames
        assert (tmp_path / f"clip.{ext}").stat().st_size > 0
