"""Left/right mirroring maps (phase-based mirroring, docs/method.md sec. 3).

The world and root-centred frames are x forward, y left, z up, so the sagittal mirror is the
reflection ``S = diag(1, -1, 1)``. Under ``S``

- a position or linear velocity ``v`` becomes ``S v`` (lateral component negated);
- an angular velocity (a pseudo-vector) becomes ``-S w`` (roll and yaw rates negated);
- a rotation ``R`` becomes ``S R S``; in the 6-D form (first two columns of ``R``) that is a
  sign per entry: column 0 gets ``S``, column 1 gets ``-S``;
- right and left bodies, joints, muscles and (R, L) pairs swap.

Joint angles: myolegs and the upper body define the left-side axes as the mirror images of
the right-side ones (hip adduction +x on the right, -x on the left, ...), so a leg or arm
angle swaps sides with its sign kept; the two midline DoFs that turn the trunk sideways,
``lumbar_bending`` and ``lumbar_rotation``, change sign; ``lumbar_extension`` is unchanged.
``tests/integration/test_mirror.py`` checks these signs kinematically: the mirrored joint angles put every
body at the reflection of its unmirrored position.

Every map here is a permutation plus a sign (an involution): ``x' = x[perm] * sign``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# Midline DoFs whose angle flips sign under the sagittal mirror.
MIDLINE_ODD = ("lumbar_bending", "lumbar_rotation")
POS_SIGN = np.array([1.0, -1.0, 1.0])  # positions, linear velocities
AXIAL_SIGN = -POS_SIGN  # angular velocities
ROT6_SIGN = np.concatenate([POS_SIGN, -POS_SIGN])  # 6-D rotation: columns 0 and 1 of S R S


def other_side(name: str) -> str:
    """``foo_r`` <-> ``foo_l``; names without a side suffix map to themselves."""
    if name.endswith("_r"):
        return name[:-2] + "_l"
    if name.endswith("_l"):
        return name[:-2] + "_r"
    return name


def name_permutation(names: Sequence[str]) -> np.ndarray:
    """Index of each name's other-side counterpart; raises when one is missing."""
    index = {n: i for i, n in enumerate(names)}
    missing = [n for n in names if other_side(n) not in index]
    if missing:
        raise ValueError(f"no mirror counterpart for {missing} among {list(names)}")
    return np.array([index[other_side(n)] for n in names])


@dataclass(frozen=True)
class SignedPermutation:
    """``x' = x[..., perm] * sign`` on the last axis; applying it twice is the identity."""

    perm: np.ndarray
    sign: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.perm)
        if self.sign.shape != (n,) or not np.array_equal(np.sort(self.perm), np.arange(n)):
            raise ValueError(f"perm {self.perm} must be a permutation of 0..{n - 1} with a sign per entry")
        if not (
            np.array_equal(self.perm[self.perm], np.arange(n))
            and np.array_equal(self.sign * self.sign[self.perm], np.ones(n))
        ):
            raise ValueError("a mirror map must be an involution (perm[perm] = id, sign * sign[perm] = 1)")

    def __len__(self) -> int:
        return len(self.perm)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return x[..., self.perm] * self.sign

    def where(self, x: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Mirror rows ``x[mask]`` (mask over the leading axis), a copy."""
        out = np.array(x, copy=True)
        if mask.any():
            out[mask] = self(x[mask])
        return out

    @staticmethod
    def concat(parts: Sequence[SignedPermutation]) -> SignedPermutation:
        perms, signs, offset = [], [], 0
        for p in parts:
            perms.append(p.perm + offset)
            signs.append(p.sign)
            offset += len(p)
        return SignedPermutation(np.concatenate(perms), np.concatenate(signs).astype(float))

    @staticmethod
    def identity(n: int) -> SignedPermutation:
        return SignedPermutation(np.arange(n), np.ones(n))

    @staticmethod
    def blocks(block_perm: np.ndarray, block_sign: np.ndarray) -> SignedPermutation:
        """Blocks of width ``len(block_sign)`` permuted by ``block_perm``, each entry signed."""
        width = len(block_sign)
        perm = (np.asarray(block_perm)[:, None] * width + np.arange(width)).reshape(-1)
        return SignedPermutation(perm, np.tile(np.asarray(block_sign, float), len(block_perm)))


def joint_mirror(names: Sequence[str]) -> SignedPermutation:
    """Mirror of joint angles (or velocities, torques, residual targets) named ``names``."""
    sign = np.array([-1.0 if n in MIDLINE_ODD else 1.0 for n in names])
    return SignedPermutation(name_permutation(names), sign)


def pair_mirror(width: int = 1) -> SignedPermutation:
    """Swap of an (R, L) pair of blocks of ``width`` entries (contacts, exo torque history)."""
    return SignedPermutation.blocks(np.array([1, 0]), np.ones(width))


class PoseMirror:
    """Mirror of full MuJoCo states (qpos, qvel) of a :class:`~exoplore.sim.model.HumanModel`.

    The free root is reflected (position ``S p``, quaternion ``(w, -x, y, -z)``, linear
    velocity ``S v``, body-frame angular velocity ``-S w``; the standing root frame is the world
    frame), independent DoFs are mirrored by :func:`joint_mirror`, and the knee/patella DoFs
    slaved to the knees are put back on their couplings. Used by tests and data augmentation.
    """

    def __init__(self, human) -> None:
        self.human = human
        names = [human.dof_names[d] for d in human.pd_dofs]
        self.pd = joint_mirror(names)
        self.pd_qpos = np.asarray(human.pd_qpos)
        self.pd_dofs = np.asarray(human.pd_dofs)

    def qpos(self, qpos: np.ndarray) -> np.ndarray:
        q = np.array(qpos, dtype=float, copy=True)
        q[..., 0:3] *= POS_SIGN
        q[..., 3:7] *= np.array([1.0, -1.0, 1.0, -1.0])
        q[..., self.pd_qpos] = self.pd(np.asarray(qpos)[..., self.pd_qpos])
        return self.human.consistent_qpos(q)

    def qvel(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """Mirrored qvel; the dependent DoFs follow the mirrored knee velocities."""
        v = np.array(qvel, dtype=float, copy=True)
        v[..., 0:3] *= POS_SIGN
        v[..., 3:6] *= AXIAL_SIGN
        v[..., self.pd_dofs] = self.pd(np.asarray(qvel)[..., self.pd_dofs])
        coupling = self.human.coupling
        mq = self.qpos(qpos)
        v[..., coupling.dep_dofs] = coupling.derivative(mq) * v[..., coupling.knee_dofs]
        return v
