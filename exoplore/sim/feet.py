"""Foot contact: box feet (as in the paper's model) or myolegs' own foot capsules.

``box``: one box under each calcaneus and one under each toes segment, each the axis-aligned
bounding box (in its body frame) of myolegs' foot collision geoms of that body, so the sole
and the foot outline stay where the model's authors put them; myolegs' foot geoms and the
foot-foot contact pairs are switched off. ``model``: myolegs' capsules/ellipsoid as shipped.
"""

from __future__ import annotations

import mujoco
import numpy as np

FOOT_BODIES = ("calcn_r", "toes_r", "calcn_l", "toes_l")
FOOT_FRICTION = (1.0, 0.005, 0.0001)
Box = tuple[np.ndarray, np.ndarray]  # (centre, half size) in the body frame


def _half_extent(model: mujoco.MjModel, g: int) -> np.ndarray:
    """Half extent along the body axes of geom ``g`` about its centre."""
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[g])
    rot = rot.reshape(3, 3)
    size = model.geom_size[g]
    kind = model.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return np.abs(rot[:, 2]) * size[1] + size[0]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.full(3, size[0])
    if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return np.sqrt(((rot * size) ** 2).sum(axis=1))
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return np.abs(rot) @ size
    raise ValueError(f"foot geom {model.geom(g).name!r} has unsupported type {kind}")


def collision_geoms(model: mujoco.MjModel, body: str) -> list[int]:
    b = model.body(body).id
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] == b and model.geom_contype[g] != 0]


def foot_boxes(model: mujoco.MjModel) -> dict[str, Box]:
    """Body -> (centre, half size) of the bounding box of its collision geoms (body frame)."""
    boxes = {}
    for body in FOOT_BODIES:
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for g in collision_geoms(model, body):
            ext = _half_extent(model, g)
            lo = np.minimum(lo, model.geom_pos[g] - ext)
            hi = np.maximum(hi, model.geom_pos[g] + ext)
        if not np.all(np.isfinite(lo)):
            raise ValueError(f"body {body!r} has no collision geoms to size its foot box from")
        boxes[body] = ((lo + hi) / 2, (hi - lo) / 2)
    return boxes


def flatten_soles(model: mujoco.MjModel, qpos: np.ndarray, boxes: dict[str, Box]) -> dict[str, Box]:
    """Extend each box downwards to the lowest box bottom of its foot at pose ``qpos`` (the
    myolegs toes sit ~2 mm below the heel), so a foot stands flat on both of its boxes."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    bottom, axis = {}, {}
    for body, (centre, half) in boxes.items():
        b = model.body(body).id
        rot = data.xmat[b].reshape(3, 3)
        axis[body] = int(np.argmax(np.abs(rot[2])))  # body axis closest to world z
        bottom[body] = (data.xpos[b] + rot @ centre)[2] - np.abs(rot[2]) @ half
    out = {}
    for body, (centre, half) in boxes.items():
        sole = min(v for k, v in bottom.items() if k[-1] == body[-1])
        grow = bottom[body] - sole
        rot_z = data.xmat[model.body(body).id].reshape(3, 3)[2, axis[body]]
        centre, half = centre.copy(), half.copy()
        half[axis[body]] += grow / 2
        centre[axis[body]] -= np.sign(rot_z) * grow / 2
        out[body] = (centre, half)
    return out


def use_box_feet(spec: mujoco.MjSpec, compiled: mujoco.MjModel, standing_qpos: np.ndarray) -> None:
    """Replace myolegs' foot collision geoms by flat-soled boxes; ``compiled`` is ``spec``
    compiled, ``standing_qpos`` its neutral standing pose."""
    boxes = flatten_soles(compiled, standing_qpos, foot_boxes(compiled))
    old = {compiled.geom(g).name for body in FOOT_BODIES for g in collision_geoms(compiled, body)}
    for name in old:
        geom = spec.geom(name)
        geom.contype, geom.conaffinity = 0, 0
    for pair in list(spec.pairs):
        if pair.geomname1 in old or pair.geomname2 in old:
            spec.delete(pair)
    for body, (centre, half) in boxes.items():
        spec.body(body).add_geom(
            name=f"{body}_box",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=centre.tolist(),
            size=half.tolist(),
            contype=1,
            conaffinity=0,
            condim=3,
            friction=list(FOOT_FRICTION),
            margin=0.001,
            mass=0.0,
            group=4,
            rgba=[0.8, 0.7, 0.5, 0.4],
        )
