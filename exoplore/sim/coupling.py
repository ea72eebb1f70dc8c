"""Knee couplings of myolegs: DoFs slaved to the knee angle by polynomial joint equalities.

Each of the 7 dependent DoFs per leg (tibia translations/rotations, patella DoFs) follows
MuJoCo's joint-equality polynomial of its knee angle,

    q_dep - q_dep0 = c0 + c1 x + c2 x^2 + c3 x^3 + c4 x^4,   x = q_knee - q_knee0,

with q0 the model's ``qpos0``. Working on the independent coordinates q_ind (free root,
7 per leg, upper body), q = phi(q_ind) and qdot = G qdot_ind with G = identity on the
independent DoFs plus ``dphi/dx`` in the knee column of each dependent DoF. A generalized
force f on all DoFs acts on the independent coordinates as ``G^T f`` (virtual work): the
dependent DoFs' components are added to their knee with weight ``dphi/dx``.
"""

from __future__ import annotations

import mujoco
import numpy as np


class KneeCoupling:
    """Vectorised evaluation of the joint-equality couplings of a compiled model.

    ``indep_dofs``: the DoF addresses of the independent coordinates, in the order used for
    the projected vectors (see :meth:`project`); default: every DoF that no coupling slaves,
    in MuJoCo's DoF order.
    """

    def __init__(self, model: mujoco.MjModel, indep_dofs: np.ndarray | None = None) -> None:
        eqs = [
            e
            for e in range(model.neq)
            if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and model.eq_obj2id[e] >= 0
        ]
        if not eqs:
            raise ValueError("model has no joint-to-joint equality couplings")
        j_dep = model.eq_obj1id[eqs]
        j_knee = model.eq_obj2id[eqs]
        self.eq_ids = np.asarray(eqs)
        self.names = tuple(model.joint(j).name for j in j_dep)
        self.dep_qpos = model.jnt_qposadr[j_dep].copy()
        self.dep_dofs = model.jnt_dofadr[j_dep].copy()
        self.knee_qpos = model.jnt_qposadr[j_knee].copy()
        self.knee_dofs = model.jnt_dofadr[j_knee].copy()
        self.coef = model.eq_data[eqs, :5].copy()  # (n_dep, 5): c0..c4
        self.dep_ref = model.qpos0[self.dep_qpos].copy()
        self.knee_ref = model.qpos0[self.knee_qpos].copy()
        # derivative coefficients: d/dx sum c_k x^k = sum k c_k x^(k-1)
        self._dcoef = self.coef[:, 1:] * np.arange(1, 5)
        if indep_dofs is None:
            indep_dofs = np.setdiff1d(np.arange(model.nv), self.dep_dofs)
        indep_dofs = np.asarray(indep_dofs)
        col = {int(d): i for i, d in enumerate(indep_dofs)}
        missing = [self.names[i] for i, d in enumerate(self.knee_dofs) if int(d) not in col]
        if missing:
            raise ValueError(f"knee DoF of {missing} is not among the independent DoFs")
        self.indep_dofs = indep_dofs
        self.nv = model.nv
        self.knee_cols = np.array([col[int(d)] for d in self.knee_dofs])
        # (n_dep, n_ind) 0/1 scatter of each dependent DoF onto its knee column
        self._scatter = np.zeros((len(eqs), len(indep_dofs)))
        self._scatter[np.arange(len(eqs)), self.knee_cols] = 1.0

    @property
    def n_dep(self) -> int:
        return len(self.eq_ids)

    def _x(self, qpos: np.ndarray) -> np.ndarray:
        return qpos[..., self.knee_qpos] - self.knee_ref

    def dependent_values(self, qpos: np.ndarray) -> np.ndarray:
        """q_dep that satisfies every coupling at the knee angles in ``qpos`` (..., n_dep)."""
        x = self._x(qpos)
        c = self.coef
        return self.dep_ref + c[:, 0] + x * (c[:, 1] + x * (c[:, 2] + x * (c[:, 3] + x * c[:, 4])))

    def derivative(self, qpos: np.ndarray) -> np.ndarray:
        """dq_dep / dq_knee at the knee angles in ``qpos`` (..., n_dep)."""
        x = self._x(qpos)
        d = self._dcoef
        return d[:, 0] + x * (d[:, 1] + x * (d[:, 2] + x * d[:, 3]))

    def enforce(self, qpos: np.ndarray) -> np.ndarray:
        """Copy of ``qpos`` (..., nq) with every dependent DoF put on its coupling."""
        out = np.array(qpos, dtype=float, copy=True)
        out[..., self.dep_qpos] = self.dependent_values(out)
        return out

    def residual(self, qpos: np.ndarray) -> np.ndarray:
        """Coupling violation q_dep - phi(q_knee) (..., n_dep); MuJoCo's equality ``efc_pos``."""
        return qpos[..., self.dep_qpos] - self.dependent_values(qpos)

    def project(self, force: np.ndarray, qpos: np.ndarray) -> np.ndarray:
        """``G^T force``: generalized force (..., nv) on the independent coordinates (..., n_ind)."""
        out = force[..., self.indep_dofs]
        out += (self.derivative(qpos) * force[..., self.dep_dofs]) @ self._scatter
        return out

    def velocity_map(self, qpos: np.ndarray) -> np.ndarray:
        """G (..., nv, n_ind) with qdot = G qdot_ind (so M_ind = G^T M G)."""
        lead = qpos.shape[:-1]
        g = np.zeros((*lead, self.nv, len(self.indep_dofs)))
        g[..., self.indep_dofs, np.arange(len(self.indep_dofs))] = 1.0
        g[..., self.dep_dofs, self.knee_cols] = self.derivative(qpos)
        return g
