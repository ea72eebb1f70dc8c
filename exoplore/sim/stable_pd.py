"""Stable PD control (Tan, Liu & Turk 2011), batched over N simulations.

Explicit PD, ``tau = -Kp (q - q_target) - Kv qd``, goes unstable once ``sqrt(kp / I) * dt``
is large (light segments such as the toes at kp = 250 and dt = 2 ms). Stable PD evaluates the
spring at the next position ``q + qd dt`` and the damper at the next velocity
``qd + qdd dt``, with ``qdd`` from the dynamics including the PD force itself:

    Mt  = M + dt Kv
    qdd = Mt^-1 (-C - Kp (q + qd dt - q_target) - Kv qd + tau_ext)
    tau = -Kp (q + qd dt - q_target) - Kv (qd + qdd dt)

Tan et al. also damp against a desired velocity, ``-Kv (qd + qdd dt - qd_target)``; the
authors' implementation damps the absolute velocity, as written above. Passing
``qvel - qd_target`` as ``qvel`` gives Tan's form exactly (``qvel`` enters only the damper
terms), which is what ``env.pd_damping=tracking`` does.

Everything is in velocity (DoF) space. The caller passes the position error
``q + qd dt - q_target`` per DoF, computed on hinge/slide DoFs (0 for the free root), so
quaternions never enter here. DoFs with kp = kv = 0 (the free root, DoFs slaved by equality
constraints) get zero torque but still take part in the whole-body ``qdd`` prediction.

Notes (tested in tests/integration/test_stable_pd.py):
- Pass every known generalized force as ``tau_ext`` (passive, muscle, exo, last step's
  constraint force). Forces left out are seen by the ``Kv qdd dt`` term as an error in the
  predicted acceleration and shift the resting pose; with them in, the resting error is
  exactly ``load / kp``.
- With MuJoCo's semi-implicit Euler the scheme stays stable while ``kv > kp dt``; the default
  ``kv = sqrt(2 kp)`` satisfies it up to ``kp = 2 / dt^2`` (5e5 at dt = 2 ms).
- Two solves of the same formula: ``__call__`` (dense M, one batched LU) is the reference;
  ``torque_csr`` (the env's hot path) takes M in MuJoCo's sparse layout and uses MuJoCo's
  sparse factorisation, ~4x faster at (64, 45, 45), equal to the LU to rounding (~1e-15).
"""

from __future__ import annotations

import fnmatch
from collections.abc import Mapping, Sequence

import mujoco
import numpy as np


def gains_by_name(dof_names: Sequence[str], gains: Mapping[str, float], default: float = 0.0) -> np.ndarray:
    """Gain per DoF from ``{pattern: gain}``; DoFs matching no pattern get ``default``.

    A pattern is an fnmatch glob (``"hip_flexion_*"``, ``"knee_angle_[rl]"``); a pattern
    without glob characters is a prefix (``"hip"`` matches every ``hip...`` DoF). The first
    matching pattern in the mapping's order wins, so put specific patterns first. The human's
    gains: ``model.kp``, by default :data:`exoplore.constants.DEFAULT_KP`.
    """
    out = np.full(len(dof_names), float(default))
    patterns = [(p if any(c in p for c in "*?[") else p + "*", float(g)) for p, g in gains.items()]
    for pattern, gain in patterns:
        if not np.isfinite(gain) or gain < 0:
            raise ValueError(f"gain for {pattern!r} is {gain}; allowed: a finite gain >= 0")
    for i, name in enumerate(dof_names):
        for pattern, gain in patterns:
            if fnmatch.fnmatchcase(name, pattern):
                out[i] = gain
                break
    return out


def critical_damping(kp: np.ndarray) -> np.ndarray:
    """kv = sqrt(2 kp) (docs/method.md sec. 5, impl)."""
    return np.sqrt(2.0 * np.asarray(kp, dtype=float))


class StablePD:
    """Batched stable PD: ``spd(M, bias, qvel, pos_error, tau_ext) -> tau`` (all (N, nv)).

    ``kp``, ``kv``: (nv,) diagonal gains; ``kv=None`` means ``sqrt(2 kp)``. ``dt``: the
    physics time step the torque is held for.
    """

    def __init__(self, kp: np.ndarray, kv: np.ndarray | None, dt: float) -> None:
        kp = np.asarray(kp, dtype=float)
        if kp.ndim != 1 or not np.all(np.isfinite(kp) & (kp >= 0)):
            raise ValueError(f"kp={kp} is not allowed; kp and kv must be (nv,) vectors, finite and >= 0")
        kv = critical_damping(kp) if kv is None else np.asarray(kv, dtype=float)
        if kv.shape != kp.shape or not np.all(np.isfinite(kv) & (kv >= 0)):
            raise ValueError(f"kv={kv} is not allowed; kp and kv must be (nv,) vectors, finite and >= 0")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt={dt!r} is not allowed; allowed: a time step > 0 s")
        self.kp, self.kv, self.dt = kp, kv, float(dt)
        self.nv = kp.shape[0]
        self._shift = self.dt * self.kv  # the diagonal of dt Kv
        self._sparse: _SparseWorkspace | None = None  # torque_csr's scratch

    def __call__(
        self,
        M: np.ndarray,
        bias: np.ndarray,
        qvel: np.ndarray,
        pos_error: np.ndarray,
        tau_ext: np.ndarray | None = None,
    ) -> np.ndarray:
        """Stable-PD torque (N, nv).

        M: (N, nv, nv) dense joint-space inertia; bias: (N, nv) ``qfrc_bias`` (Coriolis,
        centrifugal, gravity); qvel: (N, nv); pos_error: (N, nv) ``q + qd dt - q_target``
        per DoF; tau_ext: (N, nv) other known generalized forces (passive, actuator, applied).
        """
        n, nv = qvel.shape[0], self.nv
        self._check(("M", M, (n, nv, nv)), bias, qvel, pos_error, tau_ext)
        mt = M + np.diag(self.dt * self.kv)  # broadcasts the diagonal over the batch
        # M is SPD and dt Kv >= 0 keeps it so; one batched LAPACK solve, no per-sim loop.
        # numpy >= 2 reads a 2-D b as a matrix, hence the explicit trailing axis.
        spring, rhs = self._spring_rhs(bias, qvel, pos_error, tau_ext)
        qdd = np.linalg.solve(mt, rhs[..., None])[..., 0]
        return self._torque(spring, qvel, qdd)

    def torque_csr(
        self,
        model: mujoco.MjModel,
        M_csr: np.ndarray,
        bias: np.ndarray,
        qvel: np.ndarray,
        pos_error: np.ndarray,
        tau_ext: np.ndarray | None = None,
        identity: np.ndarray | None = None,
    ) -> np.ndarray:
        """The torque of ``__call__`` with M given sparse, as MuJoCo keeps it.

        M_csr: (N, nM) lower triangle of M in ``MjData.M``'s CSR layout (``model.M_rownnz``,
        ``M_rowadr``, ``M_colind``); identity: optional (N,) bool, sims whose M is replaced by
        the identity (a non-finite state). Other arguments as in ``__call__``.

        ``M + dt Kv`` keeps M's sparsity, so MuJoCo's own sparse ``L^T D L`` factorisation
        (``mj_factorM`` / ``mj_solveM``: no fill-in along the kinematic tree) solves it, one sim
        at a time on a scratch MjData. The per-sim loop is deliberate: ~2.5 us per sim, where
        a batched dense LAPACK solve of (64, 45, 45) costs ~13 us (LU) or ~7 us (Cholesky) per
        sim, its per-matrix overhead dominating. Same result as the LU to rounding (~1e-15).
        A matrix MuJoCo flags (not positive definite) or a non-finite solution falls back to
        ``__call__``'s LU on the dense matrix.
        """
        n, nv = qvel.shape[0], self.nv
        if model.nv != nv:
            raise ValueError(f"model has nv={model.nv}; the gains are for nv={nv}")
        self._check(("M_csr", M_csr, (n, model.nM)), bias, qvel, pos_error, tau_ext)
        ws = self._sparse
        if ws is None or ws.model is not model or ws.n != n:
            ws = self._sparse = _SparseWorkspace(model, n, self._shift)
        vals = np.add(M_csr, ws.shift, out=ws.vals)  # dt Kv on the diagonal entries
        if identity is not None and identity.any():
            vals[identity] = ws.eye_shifted
        spring, rhs = self._spring_rhs(bias, qvel, pos_error, tau_ext)
        np.copyto(ws.rhs, rhs)  # into the buffer the precomputed row views look at
        data, dm, vals_rows, rhs_rows, out_rows = ws.data, ws.data.M, ws.vals_rows, ws.rhs_rows, ws.out_rows
        factor, solve = mujoco.mj_factorM, mujoco.mj_solveM
        for i in range(n):
            dm[:] = vals_rows[i]
            factor(model, data)
            solve(model, data, out_rows[i], rhs_rows[i])
        qdd = ws.out
        warned = int(data.warning[mujoco.mjtWarning.mjWARN_INERTIA].number)
        redo = np.ones(n, bool) if warned != ws.warned else ~np.isfinite(qdd).all(axis=1)
        ws.warned = warned
        if redo.any():
            qdd[redo] = np.linalg.solve(ws.dense(vals[redo]), rhs[redo][..., None])[..., 0]
        return self._torque(spring, qvel, qdd)

    def _check(self, matrix: tuple, bias, qvel, pos_error, tau_ext) -> None:
        n, nv = qvel.shape[0], self.nv
        for name, arr, shape in (
            matrix,
            ("bias", bias, (n, nv)),
            ("qvel", qvel, (n, nv)),
            ("pos_error", pos_error, (n, nv)),
        ):
            if arr.shape != shape:
                raise ValueError(f"{name} has shape {arr.shape}; expected {shape} (N={n}, nv={nv})")
        if tau_ext is not None and tau_ext.shape != (n, nv):
            raise ValueError(f"tau_ext has shape {tau_ext.shape}; expected {(n, nv)}")

    def _spring_rhs(self, bias, qvel, pos_error, tau_ext) -> tuple[np.ndarray, np.ndarray]:
        spring = self.kp * pos_error  # Kp (q + qd dt - q_target)
        rhs = -bias - spring - self.kv * qvel
        if tau_ext is not None:
            rhs += tau_ext
        return spring, rhs

    def _torque(self, spring: np.ndarray, qvel: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return -spring - self.kv * (qvel + qdd * self.dt)


class _SparseWorkspace:
    """torque_csr's scratch: one MjData for the per-sim factorisations, CSR index tables and
    fixed row views of the matrix, right-hand side and solution buffers (MuJoCo wants (1, nv)
    rows), so that the per-sim loop makes no array views of its own."""

    def __init__(self, model: mujoco.MjModel, n: int, shift: np.ndarray) -> None:
        nv = model.nv
        rows = np.repeat(np.arange(nv), model.M_rownnz)
        cols = np.asarray(model.M_colind, dtype=np.int64)
        diag = rows == cols
        self.model, self.n, self.nv = model, n, nv
        self.data = mujoco.MjData(model)
        self.warned = 0  # inertia warnings MuJoCo has counted on the scratch data
        self.shift = np.where(diag, shift[rows], 0.0)
        self.eye_shifted = np.where(diag, 1.0 + shift[rows], 0.0)
        self._lower, self._upper = rows * nv + cols, cols * nv + rows
        self.vals, self.rhs, self.out = np.zeros((n, model.nM)), np.zeros((n, nv)), np.zeros((n, nv))
        self.vals_rows = list(self.vals)
        self.rhs_rows = [self.rhs[i : i + 1] for i in range(n)]
        self.out_rows = [self.out[i : i + 1] for i in range(n)]

    def dense(self, vals: np.ndarray) -> np.ndarray:
        """(k, nM) CSR lower triangles -> (k, nv, nv) symmetric dense matrices."""
        out = np.zeros((vals.shape[0], self.nv * self.nv))
        out[:, self._upper] = vals
        out[:, self._lower] = vals
        return out.reshape(-1, self.nv, self.nv)
