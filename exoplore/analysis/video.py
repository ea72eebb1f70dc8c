"""Offscreen video of a rollout: replay recorded generalized positions with ``mujoco.Renderer``.

MuJoCo needs an OpenGL backend for offscreen rendering and picks it from ``MUJOCO_GL`` when
``mujoco`` is first imported: ``egl`` (headless GPU or Mesa's EGL; Debian packages ``libegl1``,
``libegl-mesa0``, ``libgl1-mesa-dri``) or ``osmesa`` (software; ``libosmesa6``). Call
:func:`use_offscreen_gl` before anything imports mujoco (the apps do, at their top); it sets
``MUJOCO_GL=egl`` unless the variable is already set. :func:`render_frames` raises
:class:`RenderError` with what to install or set when no context can be made.

Frames: the recorded states (control rate) are resampled to ``fps`` by taking, for each video
frame time, the latest recorded state at or before it; a free camera follows the pelvis
(``distance`` m, ``azimuth``/``elevation`` deg). Output by suffix: ``.mp4`` (imageio-ffmpeg,
H.264) or ``.gif`` (pillow).
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

OFFSCREEN_BACKENDS = ("egl", "osmesa")
APT_PACKAGES = {"egl": ("libegl1", "libegl-mesa0", "libgl1-mesa-dri"), "osmesa": ("libosmesa6",)}


class RenderError(RuntimeError):
    """No OpenGL context for offscreen rendering (the message says what to install or set)."""


def use_offscreen_gl(backend: str = "egl") -> str:
    """Select an offscreen GL backend for MuJoCo unless ``MUJOCO_GL`` is set; returns the one in use.

    Only effective before ``mujoco`` is imported (MuJoCo reads the variable at import)."""
    if backend not in OFFSCREEN_BACKENDS:
        raise ValueError(f"backend={backend!r} is not allowed; allowed: {', '.join(OFFSCREEN_BACKENDS)}")
    if "mujoco" not in sys.modules:
        os.environ.setdefault("MUJOCO_GL", backend)
    # PyOpenGL says at INFO that an optional speed-up is missing: noise in every app's log
    logging.getLogger("OpenGL.acceleratesupport").setLevel(logging.WARNING)
    return os.environ.get("MUJOCO_GL", "")


def frame_indices(times: np.ndarray, fps: float, max_seconds: float | None = None) -> np.ndarray:
    """For video frames at 0, 1/fps, ... up to the last recorded time (or ``max_seconds``), the
    index of the latest recorded sample at or before each frame time."""
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size == 0 or np.any(np.diff(t) <= 0):
        raise ValueError("times must be a non-empty, strictly increasing 1-D array")
    if not fps > 0:
        raise ValueError(f"fps={fps!r} must be > 0")
    end = t[-1] if max_seconds is None else min(t[-1], t[0] + float(max_seconds))
    frame_t = t[0] + np.arange(int(np.floor((end - t[0]) * fps + 1e-9)) + 1) / fps
    return np.searchsorted(t, frame_t + 1e-9, side="right") - 1


def _renderer(model, width: int, height: int, fast: bool):
    import mujoco

    vis = model.vis.global_
    vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
    if fast:
        model.vis.quality.offsamples = 0  # no multisampling (read when the context is made)
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as err:  # GL errors surface as several types (FatalError, ImportError, AttributeError)
        backend = os.environ.get("MUJOCO_GL", "") or "glfw (MUJOCO_GL unset)"
        raise RenderError(
            f"cannot create an offscreen OpenGL context with MUJOCO_GL={backend}: {err}. Set MUJOCO_GL=egl "
            f"(packages {' '.join(APT_PACKAGES['egl'])}) or MUJOCO_GL=osmesa "
            f"({' '.join(APT_PACKAGES['osmesa'])})"
            " before mujoco is imported"
        ) from err
    if fast:  # shadows and floor reflections cost ~7x on software GL (llvmpipe)
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
    return renderer


def render_frames(
    model,
    qpos: np.ndarray,
    width: int = 640,
    height: int = 480,
    *,
    track_body: str = "pelvis",
    distance: float = 3.5,
    azimuth: float = 90.0,
    elevation: float = -10.0,
    fast: bool = True,
) -> np.ndarray:
    """RGB frames [F, height, width, 3] uint8 of the states ``qpos`` [F, nq] of ``model``.

    ``fast``: no shadows, reflections or multisampling (what makes software GL ~7x slower)."""
    import mujoco

    qpos = np.asarray(qpos, dtype=float)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq or not len(qpos):
        raise ValueError(f"qpos must be [F >= 1, nq={model.nq}], got shape {qpos.shape}")
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, track_body)
    if body < 0:
        raise ValueError(f"track_body={track_body!r} is not a body of the model")
    data = mujoco.MjData(model)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance, camera.azimuth, camera.elevation = distance, azimuth, elevation
    frames = np.empty((len(qpos), height, width, 3), dtype=np.uint8)
    renderer = _renderer(model, width, height, fast)
    try:
        for i, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_forward(model, data)  # positions of bodies, tendons (muscle paths) and sites
            camera.lookat[:] = data.xpos[body]
            camera.lookat[2] = max(0.9, camera.lookat[2])  # stay at standing pelvis height after a fall
            renderer.update_scene(data, camera=camera)
            frames[i] = renderer.render()
    finally:
        renderer.close()
    return frames


def write_video(frames: np.ndarray | Sequence[np.ndarray], path: str | os.PathLike, fps: float = 25) -> Path:
    """Write RGB frames to ``path``: ``.mp4`` (H.264 via imageio-ffmpeg) or ``.gif`` (pillow)."""
    import imageio.v3 as iio

    p = Path(path)
    frames = np.asarray(frames, dtype=np.uint8)
    if frames.ndim != 4 or frames.shape[-1] != 3 or not len(frames):
        raise ValueError(f"frames must be [F >= 1, H, W, 3] uint8, got shape {frames.shape}")
    p.parent.mkdir(parents=True, exist_ok=True)
    suffix = p.suffix.lower()
    if suffix == ".mp4":
        frames = frames[:, : frames.shape[1] // 2 * 2, : frames.shape[2] // 2 * 2]  # yuv420p needs even sizes
        iio.imwrite(
            p,
            frames,
            extension=".mp4",
            plugin="FFMPEG",
            fps=fps,
            codec="libx264",
            macro_block_size=1,
            pixelformat="yuv420p",
        )
    elif suffix == ".gif":
        iio.imwrite(p, frames, extension=".gif", plugin="pillow", duration=1000.0 / fps, loop=0)
    else:
        raise ValueError(f"video path {p} must end in .mp4 or .gif")
    return p


def render_rollout(
    model,
    qpos: np.ndarray,
    times: np.ndarray,
    path: str | os.PathLike,
    *,
    fps: float = 25,
    width: int = 640,
    height: int = 480,
    max_seconds: float | None = None,
    **camera,
) -> Path:
    """Replay a recorded rollout (``qpos`` [T, nq] at ``times`` [T]) to a video file."""
    qpos = np.asarray(qpos)
    if len(qpos) != len(times):
        raise ValueError(f"qpos has {len(qpos)} states for {len(times)} times")
    idx = frame_indices(times, fps, max_seconds)
    return write_video(render_frames(model, qpos[idx], width, height, **camera), path, fps)
