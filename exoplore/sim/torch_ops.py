"""The control loop's per-substep parts in torch, on any device: stable PD, the muscle affine
map, the delayed-output-feedback exo. Each is the numpy part it is named after, computed the same
way, so that :class:`~exoplore.envs.torch_control.TorchControlLoop` can run a whole control step
where the physics lives (a GPU with MuJoCo Warp) with nothing crossing to the host inside it.

The numpy parts stay the reference (and the CPU hot path): tests/integration/test_torch_control.py
runs both on the same states. What differs by design:

- stable PD solves ``M + dt Kv`` densely (one batched LU, the reference formula of
  :meth:`~exoplore.sim.stable_pd.StablePD.__call__`), where the numpy hot path uses MuJoCo's sparse
  factorisation one sim at a time: a per-sim loop is what a GPU cannot do, a batched dense solve of
  (N, 45, 45) is what it does well;
- the bad sims (non-finite or flagged state) get their neutral inputs by ``torch.where`` on every
  substep instead of a branch, so a substep never asks the device whether a sim is bad.
"""

from __future__ import annotations

import numpy as np
import torch

from exoplore.sim.exo_controller import SIDE_SIGN, DelayedOutputFeedback
from exoplore.sim.muscles import MuscleAffineMap, MuscleCurves

# MuscleCurves' per-parameter constants, (nm,) or (N, nm) each
CURVE_CONSTANTS = (
    "g_off",
    "g_inv",
    "lmin",
    "lmax",
    "inv_left",
    "inv_right",
    "inv_v",
    "y",
    "fvmax",
    "inv_y",
    "neg_force",
    "b_off",
    "b_inv",
    "b_inv_half",
    "b_neg",
)


def tensor(x, like: torch.Tensor) -> torch.Tensor:
    """``x`` on ``like``'s device, in its dtype for floats (index arrays stay int64)."""
    x = np.asarray(x)
    if x.dtype.kind in "iub":
        return torch.as_tensor(x, device=like.device)
    return torch.as_tensor(x, dtype=like.dtype, device=like.device)


class TorchStablePD:
    """:class:`~exoplore.sim.stable_pd.StablePD` with M in MuJoCo's CSR layout, in torch."""

    def __init__(self, kp: np.ndarray, kv: np.ndarray, dt: float, model, like: torch.Tensor) -> None:
        nv = model.nv
        rows = np.repeat(np.arange(nv), model.M_rownnz)
        cols = np.asarray(model.M_colind, dtype=np.int64)
        self.nv, self.dt = nv, float(dt)
        self.kp, self.kv = tensor(kp, like), tensor(kv, like)
        self.lower, self.upper = tensor(rows * nv + cols, like), tensor(cols * nv + rows, like)
        self.shift = torch.diag(self.dt * self.kv)  # dt Kv

    def dense(self, M_csr: torch.Tensor) -> torch.Tensor:
        """(N, nM) CSR lower triangles -> (N, nv, nv) symmetric matrices."""
        out = M_csr.new_zeros(M_csr.shape[0], self.nv * self.nv)
        out[:, self.upper] = M_csr
        out[:, self.lower] = M_csr
        return out.view(-1, self.nv, self.nv)

    def torque(self, M_csr, bias, qvel, pos_error, tau_ext, bad: torch.Tensor) -> torch.Tensor:
        """Stable-PD torque (N, nv); the ``bad`` sims (N,) solve with an identity M and zero inputs."""
        eye = torch.eye(self.nv, dtype=bias.dtype, device=bias.device)
        M = torch.where(bad[:, None, None], eye, self.dense(M_csr))
        keep = ~bad[:, None]
        bias, qvel, pos_error, tau_ext = (torch.where(keep, x, 0.0) for x in (bias, qvel, pos_error, tau_ext))
        spring = self.kp * pos_error
        rhs = -bias - spring - self.kv * qvel + tau_ext
        qdd = torch.linalg.solve(M + self.shift, rhs)
        return -spring - self.kv * (qvel + qdd * self.dt)


class TorchMuscleMap:
    """:meth:`~exoplore.sim.muscles.MuscleAffineMap.dense_terms` in torch: A (dense), b, gain, bias
    and A's nonzero entries (``slots``) at the state, for the curves of :meth:`set_curves`."""

    def __init__(self, muscle_map: MuscleAffineMap, like: torch.Tensor) -> None:
        mm, coupling = muscle_map, muscle_map.human.coupling
        self.nm, self.n_rows, self.like = mm.nm, len(mm.rows), like
        cols = mm._cols
        self.cols = tensor(np.arange(cols.start, cols.stop) if isinstance(cols, slice) else cols, like)
        self.take_all, self.n_main = tensor(mm._take_all, like), mm._n_main
        self.dep_extra, self.multi_pos = tensor(mm._dep_extra, like), tensor(mm._multi_pos, like)
        self.extra_sum, self.row_scatter = tensor(mm._extra_sum, like), tensor(mm._row_scatter, like)
        self.muscle_of_slot, self.dense_pos = tensor(mm._muscle_of_slot, like), tensor(mm.dense_pos, like)
        self.knee_qpos, self.knee_ref = tensor(coupling.knee_qpos, like), tensor(coupling.knee_ref, like)
        self.dcoef = tensor(coupling._dcoef, like)  # (n_dep, 4): d/dx of the coupling polynomials
        self._curves: MuscleCurves | None = None
        self.c: dict[str, torch.Tensor] = {}

    def set_curves(self, curves: MuscleCurves) -> None:
        """The curve constants of this control step's muscle parameters (copied on change only)."""
        if curves is not self._curves:
            self._curves = curves
            self.c = {k: tensor(getattr(curves, k), self.like) for k in CURVE_CONSTANTS}

    def gain(self, length: torch.Tensor, velocity: torch.Tensor) -> torch.Tensor:
        """:meth:`MuscleCurves.gain`: active force per unit activation (<= 0)."""
        c = self.c
        L = length * c["g_inv"] + c["g_off"]
        u = torch.minimum((L - c["lmin"]) * c["inv_left"], (c["lmax"] - L) * c["inv_right"]).clamp(0.0, 1.0)
        w = 2.0 * torch.minimum(u, 1.0 - u) ** 2
        fl = torch.where(u <= 0.5, w, 1.0 - w)
        V = velocity * c["inv_v"]
        shortening = (V.clamp(-1.0, 0.0) + 1.0) ** 2
        lengthening = c["fvmax"] - (c["y"] - torch.minimum(V.clamp(min=0.0), c["y"])) ** 2 * c["inv_y"]
        return fl * torch.where(V <= 0.0, shortening, lengthening) * c["neg_force"]

    def bias(self, length: torch.Tensor) -> torch.Tensor:
        """:meth:`MuscleCurves.bias`: passive force (<= 0)."""
        c = self.c
        x = (c["b_off"] + length * c["b_inv"] - 1.0).clamp(min=0.0) * c["b_inv_half"]
        return torch.where(x <= 1.0, 0.5 * x * x, x - 0.5) * c["b_neg"]

    def moment_reduced(self, moment: torch.Tensor, qpos: torch.Tensor) -> torch.Tensor:
        """:meth:`MuscleAffineMap.moment_reduced`: projected moment arms per slot (N, n_slots)."""
        both = moment[:, self.take_all]
        arm, extra = both[:, : self.n_main], both[:, self.n_main :]
        x = qpos[:, self.knee_qpos] - self.knee_ref
        d = self.dcoef
        derivative = d[:, 0] + x * (d[:, 1] + x * (d[:, 2] + x * d[:, 3]))
        return arm.index_add(1, self.multi_pos, (extra * derivative[:, self.dep_extra]) @ self.extra_sum)

    def terms(self, qpos, moment, length, velocity):
        """(A (N, rows, nm), b (N, rows), gain, bias (N, nm), slots (N, n_slots)) at the state."""
        n = qpos.shape[0]
        ln = length[:, self.cols]
        gain, bias = self.gain(ln, velocity[:, self.cols]), self.bias(ln)
        arm = self.moment_reduced(moment, qpos)
        slots = arm * gain[:, self.muscle_of_slot]
        A = slots.new_zeros(n, self.n_rows * self.nm)
        A[:, self.dense_pos] = slots
        b = (arm * bias[:, self.muscle_of_slot]) @ self.row_scatter
        return A.view(n, self.n_rows, self.nm), b, gain, bias, slots


class TorchExo:
    """:class:`~exoplore.sim.exo_controller.DelayedOutputFeedback` stepped in torch.

    The numpy controller keeps the state between control steps (resets and parameter changes
    happen there, on the host); :meth:`load` copies it in at the start of a control step and
    :meth:`store` back at its end.
    """

    STATE = ("theta", "torque", "_u", "_hist", "_count", "_substep", "kappa", "delay_steps")

    def __init__(self, exo: DelayedOutputFeedback, like: torch.Tensor) -> None:
        if exo.signal_name not in ("sin_r_minus_sin_l", "sin_of_difference"):
            raise ValueError(f"exo signal {exo.signal_name!r} has no torch form here")
        self.exo, self.like = exo, like
        self.decimation, self.alpha = exo.decimation, exo.alpha
        self.side_sign = tensor(SIDE_SIGN, like)
        self.s: dict[str, torch.Tensor] = {}

    def signal(self, theta: torch.Tensor) -> torch.Tensor:
        right, left = theta[:, 0], theta[:, 1]
        if self.exo.signal_name == "sin_of_difference":
            return torch.sin(right - left)
        return torch.sin(right) - torch.sin(left)

    def load(self) -> None:
        self.s = {k: tensor(getattr(self.exo, k), self.like) for k in self.STATE}

    def store(self) -> None:
        for k, v in self.s.items():
            getattr(self.exo, k)[...] = v.cpu().numpy()

    def step(self, hip_angle: torch.Tensor) -> torch.Tensor:
        """One physics substep at hip flexion angles (N, 2) (R, L) -> the exo torque (N, 2)."""
        s = self.s
        due = s["_substep"] % self.decimation == 0
        filtered = self.alpha * hip_angle + (1.0 - self.alpha) * s["theta"]
        theta = torch.where(due[:, None], filtered, s["theta"])
        count = s["_count"] + due.long()
        u, hist = s["_u"], s["_hist"]
        slot = (count % u.shape[1])[:, None]
        u = u.scatter(1, slot, torch.where(due[:, None], self.signal(theta)[:, None], u.gather(1, slot)))
        delayed = u.gather(1, ((count - s["delay_steps"]) % u.shape[1])[:, None])[:, 0]
        fresh = s["kappa"][:, None] * delayed[:, None] * self.side_sign
        torque = torch.where(due[:, None], fresh, s["torque"])
        h = (count % hist.shape[1])[:, None, None].expand(-1, 1, 2)
        hist = hist.scatter(1, h, torch.where(due[:, None, None], torque[:, None], hist.gather(1, h)))
        s.update(theta=theta, _count=count, _u=u, _hist=hist, torque=torque, _substep=s["_substep"] + 1)
        return torque
