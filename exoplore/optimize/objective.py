"""Objective across M target speeds (paper Appendix "Optimizing exoskeleton with surrogate").

    L = sum_n y_hat(g_n; kappa_n, dt_n) / s + lambda_1 sum_n |kappa_n|
        + lambda_2 sum_{n<M} (|kappa_{n+1} - kappa_n| + |dt_{n+1} - dt_n|)

Conventions (ours, where the paper is silent):

* Gait ``g_n``: with ``gait="free"`` (default) the stride and cadence ratios at speed ``v_n`` are
  optimised too, under the equality constraint ``stride*1.34*cadence/1.1 = v_n`` (the paper's
  "speed constraint stride * cadence = v"; it picks the CoT-minimal gait per speed, as humans
  do). Variables per speed: ``[stride_ratio, cadence_ratio, kappa, delay]``. With
  ``gait="fixed"`` the gait per speed is given and only ``[kappa, delay]`` are free.
* The regularisers act on kappa and delay divided by their box widths (21 Nm, 0.5 s), so one
  lambda weighs a full-range jump in gain and in delay alike; the CoT is divided by a typical
  CoT ``s`` (``cot_scale``; the apps pass the dataset's median), so the lambdas are fractions
  of it: lambda_1 = 0.01 asks a full-range gain to save more than 1% of the CoT. (With y_hat
  in the generator's alpha-beta units, ~0.03, an unscaled lambda_1 = 0.01 demanded a third.)
* ``|x|`` is replaced by ``sqrt(x^2 + eps^2) - eps`` (eps = 1e-3 in those width units): smooth,
  so SLSQP/trust-constr/Adam get a gradient everywhere, and within ``eps`` of ``|x|``.
* Extra surrogate inputs that are conditions, not controls (pathology ``severity``), are held
  at the values given in ``conditions``.

Everything is batched: ``value(z)`` takes ``z`` of shape ``(..., M, P)`` (many starts at once).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence

import numpy as np
import torch
from torch import nn

from exoplore.constants import CONTROL_KEYS, EXO_KEYS
from exoplore.optimize.lhs import Box
from exoplore.optimize.speed import SPEED_PER_RATIO, stride_interval

GAIT_MODES = ("free", "fixed")


def smooth_abs(x: torch.Tensor, eps: float) -> torch.Tensor:
    return torch.sqrt(x * x + eps * eps) - eps


class SpeedSweepObjective:
    """The regularised multi-speed objective over a surrogate ``model(x_raw) -> cot``.

    ``model`` is any ``nn.Module`` with an ``input_names`` attribute (the MLP surrogate, the GP
    baseline, or an analytic landscape in tests); it is copied and evaluated in float64.
    """

    def __init__(
        self,
        model: nn.Module,
        speeds: Sequence[float],
        bounds: Mapping | Box,
        *,
        lambda_1: float = 0.0,
        lambda_2: float = 0.0,
        gait: str = "free",
        stride_ratio: Sequence[float] | None = None,
        cadence_ratio: Sequence[float] | None = None,
        conditions: Mapping[str, float] | None = None,
        abs_eps: float = 1e-3,
        cot_scale: float = 1.0,
    ) -> None:
        if gait not in GAIT_MODES:
            raise ValueError(f"gait={gait!r} is not allowed; allowed: {', '.join(GAIT_MODES)}")
        for key, val in (("lambda_1", lambda_1), ("lambda_2", lambda_2), ("abs_eps", abs_eps)):
            if not (isinstance(val, (int, float)) and val >= 0):
                raise ValueError(f"{key}={val!r} is not allowed; need a number >= 0")
        if not (isinstance(cot_scale, (int, float)) and np.isfinite(cot_scale) and cot_scale > 0):
            raise ValueError(f"cot_scale={cot_scale!r} is not allowed; need a finite typical CoT > 0")
        self.speeds = np.asarray(speeds, dtype=np.float64).reshape(-1)
        if self.speeds.size < 1:
            raise ValueError("speeds is empty; need at least one target speed")
        self.box = Box.from_mapping(bounds)
        self.gait, self.lambda_1, self.lambda_2, self.abs_eps = (
            gait,
            float(lambda_1),
            float(lambda_2),
            abs_eps,
        )
        self.cot_scale = float(cot_scale)
        tensors = [*model.parameters(), *model.buffers()]
        if all(t.dtype == torch.float64 for t in tensors):
            self.model = model.eval()  # already float64 (the GP): no copy needed
        else:
            self.model = copy.deepcopy(model).to(torch.float64).eval()  # leave the caller's model as is
        self.input_names = tuple(model.input_names)
        self.conditions = dict(conditions or {})
        missing = [n for n in self.input_names if n not in CONTROL_KEYS and n not in self.conditions]
        if missing or not set(EXO_KEYS) <= set(self.input_names):
            raise ValueError(
                f"surrogate inputs {list(self.input_names)}: need kappa and delay, and a value in "
                f"conditions for every non-control input; missing conditions: {missing}"
            )
        self.kappa_box, self.delay_box = self.box.interval("kappa"), self.box.interval("delay")
        self.kappa_width = self.kappa_box[1] - self.kappa_box[0]
        self.delay_width = self.delay_box[1] - self.delay_box[0]
        m = self.speeds.size
        if gait == "free":
            self.var_names = CONTROL_KEYS
            sbox, cbox = self.box.interval("stride_ratio"), self.box.interval("cadence_ratio")
            self.stride_lo, self.stride_hi = np.array([stride_interval(v, sbox, cbox) for v in self.speeds]).T
            self.lower = np.tile([sbox[0], cbox[0], self.kappa_box[0], self.delay_box[0]], (m, 1))
            self.upper = np.tile([sbox[1], cbox[1], self.kappa_box[1], self.delay_box[1]], (m, 1))
        else:
            self.var_names = EXO_KEYS
            if stride_ratio is None or cadence_ratio is None:
                # Default fixed gait: both ratios scaled equally to reach the speed.
                stride_ratio = cadence_ratio = np.sqrt(self.speeds / SPEED_PER_RATIO)
            self.fixed_stride = np.broadcast_to(np.asarray(stride_ratio, dtype=float), (m,)).copy()
            self.fixed_cadence = np.broadcast_to(np.asarray(cadence_ratio, dtype=float), (m,)).copy()
            bad = np.abs(self.fixed_stride * self.fixed_cadence * SPEED_PER_RATIO - self.speeds) > 1e-6
            if bad.any():
                raise ValueError(
                    f"fixed gait does not reach speeds {self.speeds[bad].tolist()}: need "
                    "stride_ratio*cadence_ratio*1.34/1.1 = speed"
                )
            self.lower = np.tile([self.kappa_box[0], self.delay_box[0]], (m, 1))
            self.upper = np.tile([self.kappa_box[1], self.delay_box[1]], (m, 1))

    @property
    def n_speeds(self) -> int:
        return int(self.speeds.size)

    @property
    def n_unit(self) -> int:
        """Free coordinates per speed once the speed constraint is eliminated."""
        return 3 if self.gait == "free" else 2

    def _t(self, a) -> torch.Tensor:
        return torch.as_tensor(a, dtype=torch.float64)

    def gait_of(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.gait == "free":
            return z[..., 0], z[..., 1]
        shape = z.shape[:-1]
        return self._t(self.fixed_stride).expand(shape), self._t(self.fixed_cadence).expand(shape)

    def split(self, z: torch.Tensor) -> dict[str, torch.Tensor]:
        stride, cadence = self.gait_of(z)
        return dict(zip(CONTROL_KEYS, (stride, cadence, z[..., -2], z[..., -1]), strict=True))

    def cot(self, z: torch.Tensor) -> torch.Tensor:
        """Surrogate CoT per speed, shape ``(..., M)``."""
        parts = self.split(z)
        cols = [
            parts[n] if n in parts else torch.full_like(parts["kappa"], float(self.conditions[n]))
            for n in self.input_names
        ]
        return self.model(torch.stack(cols, dim=-1))

    def per_speed(self, z: torch.Tensor) -> torch.Tensor:
        """The terms of one speed alone, ``y_hat / s + lambda_1 |kappa|``, shape ``(..., M)``."""
        z = self._t(z)
        cost = self.cot(z) / self.cot_scale
        if self.lambda_1:
            cost = cost + self.lambda_1 * smooth_abs(z[..., -2] / self.kappa_width, self.abs_eps)
        return cost

    def value(self, z: torch.Tensor) -> torch.Tensor:
        """Objective per start, shape ``(...)``."""
        z = self._t(z)
        kappa, delay = z[..., -2] / self.kappa_width, z[..., -1] / self.delay_width
        total = self.per_speed(z).sum(-1)
        if self.lambda_2 and self.n_speeds > 1:
            jumps = smooth_abs(kappa.diff(dim=-1), self.abs_eps) + smooth_abs(
                delay.diff(dim=-1), self.abs_eps
            )
            total = total + self.lambda_2 * jumps.sum(-1)
        return total

    def speed_residual(self, z: torch.Tensor) -> torch.Tensor:
        """``stride*cadence*1.34/1.1 - v_n`` per speed (zero when the constraint holds)."""
        stride, cadence = self.gait_of(self._t(z))
        return stride * cadence * SPEED_PER_RATIO - self._t(self.speeds)

    def speed_residual_jacobian(self, z_flat: np.ndarray) -> np.ndarray:
        """``(M, M*P)`` Jacobian of :meth:`speed_residual` for flat ``z`` (free gait only)."""
        z = np.asarray(z_flat, dtype=float).reshape(self.n_speeds, -1)
        jac = np.zeros((self.n_speeds, z.size))
        rows = np.arange(self.n_speeds)
        jac[rows, rows * 4] = z[:, 1] * SPEED_PER_RATIO
        jac[rows, rows * 4 + 1] = z[:, 0] * SPEED_PER_RATIO
        return jac

    def speed_residual_hessian(self, weights: np.ndarray) -> np.ndarray:
        """``sum_n weights_n * d^2 r_n / dz^2`` (constant: the constraint is bilinear)."""
        size = self.n_speeds * 4
        hess = np.zeros((size, size))
        rows = np.arange(self.n_speeds) * 4
        hess[rows, rows + 1] = hess[rows + 1, rows] = np.asarray(weights) * SPEED_PER_RATIO
        return hess

    def from_unit(self, u: torch.Tensor) -> torch.Tensor:
        """Feasible ``z`` from ``u`` in [0, 1]^(..., M, n_unit): the speed constraint holds exactly.

        Free gait: ``u[..., 0]`` places the stride inside the strides that reach ``v_n`` with an
        in-box cadence; the cadence follows from the constraint. Used by Adam (``u = sigmoid``)
        and to draw feasible starts for every optimiser.
        """
        u = self._t(u)
        kappa = self.kappa_box[0] + u[..., -2] * (self.kappa_box[1] - self.kappa_box[0])
        delay = self.delay_box[0] + u[..., -1] * (self.delay_box[1] - self.delay_box[0])
        if self.gait == "fixed":
            return torch.stack([kappa, delay], dim=-1)
        lo, hi = self._t(self.stride_lo), self._t(self.stride_hi)
        stride = lo + u[..., 0] * (hi - lo)
        cadence = self._t(self.speeds) / SPEED_PER_RATIO / stride
        return torch.stack([stride, cadence, kappa, delay], dim=-1)
