"""Delayed output feedback controller of the GEMS hip exoskeleton, batched over N sims.

Paper eq. (1): ``tau_exo(t) = kappa * u(t - dt)``, ``u = sin(theta_r) - sin(theta_l)`` with
theta the low-pass filtered hip flexion angles (docs/method.md sec. 6). Authors' implementation:
EMA filter ``th <- 0.05 raw + 0.95 th`` at 100 Hz, delay buffer read ``int(dt * 100)``
samples back, ``tau_R = -kappa u(t - dt)``, ``tau_L = +kappa u(t - dt)``.

Conventions: side order is (R, L) on every (N, 2) array; hip flexion positive (OpenSim),
torque positive = flexion torque on the hip-flexion DoF; kappa in Nm, delay in seconds.

Sign, and why it assists: with no delay the law is a spring between the thighs. Right thigh
ahead (theta_r > theta_l) gives u > 0, so tau_R < 0 extends the right hip and tau_L > 0
flexes the left one: the torque pulls the legs together, which is the "stiffness" reading
of kappa in the paper. A spring does no net work. Delaying it by a phase lag phi (the EMA's
own lag plus omega * dt) turns it into energy injection: for antiphase hips
``theta_r = -theta_l = A sin(wt)`` the mean power per side is ``2 kappa J1(B) A w sin(phi)``
(B = filtered amplitude), positive for 0 < phi < pi. At the reference cycle (1.1 s) the EMA
lags 46.5 deg, so delays up to 0.40 s assist and 0.41-0.5 s resist. With the paper's
(8 Nm, 0.25 s) on the reference gait, tau_R flexes the right hip through swing and extends it
through stance push-off, i.e. it assists. The sign agrees with the paper's delayed-feedback
assistance, so the authors' sign is kept (tests/unit/test_exo_controller.py documents both the
static spring and the delayed assistance).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from exoplore.constants import KAPPA_PER_UNIT_GAIN

# impl: the authors sample a unit gain k in [0, 0.7] and apply K = 30 Nm * k; configs here
# carry kappa in Nm (paper range [0, 21] Nm). Convert with these two helpers only.


def kappa_from_unit_gain(k: np.ndarray | float) -> np.ndarray:
    return np.asarray(k, dtype=float) * KAPPA_PER_UNIT_GAIN


def unit_gain_from_kappa(kappa_nm: np.ndarray | float) -> np.ndarray:
    return np.asarray(kappa_nm, dtype=float) / KAPPA_PER_UNIT_GAIN


SIGNALS: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
    "sin_r_minus_sin_l": lambda right, left: np.sin(right) - np.sin(left),  # paper eq. (1)
    "sin_of_difference": lambda right, left: np.sin(right - left),  # form seen on the project page
}

# Torque sign per side (R, L) applied to kappa * u(t - dt).
SIDE_SIGN = np.array([-1.0, 1.0])


class DelayedOutputFeedback:
    """N delayed-output-feedback hip controllers stepped together at the physics rate.

    Call :meth:`step` once per physics substep with the current hip flexion angles; every
    ``sim_hz // exo_hz`` substeps (counted per sim from its last reset) the filter, delay
    buffer and torque update, and the torque is held in between.

    Observation history (:meth:`history`, (N, 2, n_short + n_long), side-major, newest
    first): ``n_short`` consecutive 100 Hz torques (lags 0 .. 0.15 s by default), then
    ``n_long`` torques every ``long_stride`` samples continuing after them (lags 0.16 ..
    1.06 s by default: about one reference gait cycle). 2 x (16 + 16) = the paper's 64
    numbers. Flatten with ``reshape(N, -1)`` (R block, then L block); mirroring L<->R is a
    flip of axis 1, with no sign change (flexion positive on both sides).
    """

    def __init__(
        self,
        num_sims: int,
        *,
        sim_hz: int = 500,
        exo_hz: int = 100,
        alpha: float = 0.05,
        signal: str = "sin_r_minus_sin_l",
        max_delay: float = 0.5,
        n_short: int = 16,
        n_long: int = 16,
        long_stride: int = 6,
    ) -> None:
        if num_sims < 1:
            raise ValueError(f"num_sims={num_sims!r} is not allowed; allowed: an integer >= 1")
        if exo_hz <= 0 or sim_hz % exo_hz != 0:
            raise ValueError(
                f"exo_hz={exo_hz!r} is not allowed; allowed: a positive divisor of sim_hz={sim_hz}"
            )
        if not 0.0 < alpha <= 1.0:
            raise ValueError(f"alpha={alpha!r} is not allowed; allowed: (0, 1]")
        if signal not in SIGNALS:
            raise ValueError(f"unknown exo signal {signal!r}; allowed: {', '.join(SIGNALS)}")
        if not max_delay >= 0.0:
            raise ValueError(f"max_delay={max_delay!r} is not allowed; allowed: >= 0 s")
        if n_short < 1 or n_long < 0 or long_stride < 1:
            raise ValueError(
                f"history sizes n_short={n_short}, n_long={n_long}, long_stride={long_stride}; "
                "allowed: n_short >= 1, n_long >= 0, long_stride >= 1"
            )
        self.num_sims = int(num_sims)
        self.exo_hz = int(exo_hz)
        self.decimation = sim_hz // exo_hz
        self.alpha = float(alpha)
        self.signal_name = signal
        self._signal = SIGNALS[signal]
        self.max_delay = float(max_delay)
        n = self.num_sims

        self.kappa = np.zeros(n)  # Nm
        self.delay = np.zeros(n)
        self.delay_steps = np.zeros(n, dtype=np.int64)
        self.theta = np.zeros((n, 2))  # filtered hip flexion (R, L)
        self.torque = np.zeros((n, 2))  # held output (R, L)
        # Ring buffers written at slot count % length; count = samples since reset.
        self._u = np.zeros((n, self.delay_samples(self.max_delay) + 1))
        self.history_lags = np.concatenate([np.arange(n_short), n_short + long_stride * np.arange(n_long)])
        self._hist = np.zeros((n, int(self.history_lags[-1]) + 1, 2))
        self._count = np.zeros(n, dtype=np.int64)
        self._substep = np.zeros(n, dtype=np.int64)

    # ------------------------------------------------------------------ parameters
    def delay_samples(self, delay: np.ndarray | float) -> np.ndarray:
        """Delay in 100 Hz samples, ``int(dt * exo_hz)`` as the authors do (+1e-9 so that a
        delay written as 0.29 s is 29 samples, not 28 from float rounding)."""
        return np.floor(np.asarray(delay, dtype=float) * self.exo_hz + 1e-9).astype(np.int64)

    @property
    def history_lags_s(self) -> np.ndarray:
        return self.history_lags / self.exo_hz

    def set_params(self, ids, kappa, delay) -> None:
        """Per-sim gain (Nm) and delay (s); scalars broadcast over ``ids``. The held torque
        is recomputed from the buffered signal at once; past history entries are kept."""
        ids = self._ids(ids)
        kappa = np.broadcast_to(np.asarray(kappa, dtype=float), ids.shape)
        delay = np.broadcast_to(np.asarray(delay, dtype=float), ids.shape)
        if not np.all(np.isfinite(kappa)):
            raise ValueError(f"kappa={kappa} is not allowed; allowed: finite gains in Nm")
        if not np.all((delay >= 0.0) & (delay <= self.max_delay)):
            raise ValueError(f"delay={delay} is not allowed; allowed: [0, {self.max_delay}] s")
        self.kappa[ids] = kappa
        self.delay[ids] = delay
        self.delay_steps[ids] = self.delay_samples(delay)
        self.torque[ids] = self._delayed_torque(ids)

    # ------------------------------------------------------------------ state
    def reset(self, ids, hip_angle: np.ndarray, kappa=None, delay=None) -> None:
        """Restart sims ``ids`` from hip flexion angles (len(ids), 2), optionally with new
        parameters. The filter starts at the given angles and the delay buffer and torque
        history are filled as if the pose had been held still for longer than the maximum
        delay, so the output is continuous (held ``-/+ kappa u0``) from the first substep."""
        ids = self._ids(ids)
        hip_angle = np.asarray(hip_angle, dtype=float).reshape(ids.size, 2)
        if kappa is not None or delay is not None:
            self.set_params(
                ids,
                self.kappa[ids] if kappa is None else kappa,
                self.delay[ids] if delay is None else delay,
            )
        self.theta[ids] = hip_angle
        self._u[ids] = self._signal(hip_angle[:, 0], hip_angle[:, 1])[:, None]
        self._count[ids] = 0
        self._substep[ids] = 0
        self.torque[ids] = self._delayed_torque(ids)
        self._hist[ids] = self.torque[ids][:, None, :]

    def step(self, hip_angle: np.ndarray) -> np.ndarray:
        """Advance one physics substep given hip flexion angles (N, 2) (R, L); returns the
        exo torque (N, 2) to apply during this substep."""
        if hip_angle.shape != (self.num_sims, 2):
            raise ValueError(f"hip_angle has shape {hip_angle.shape}; expected {(self.num_sims, 2)} (R, L)")
        due = self._substep % self.decimation == 0
        if due.all():
            self._update(slice(None), hip_angle)
        elif due.any():
            ids = np.flatnonzero(due)
            self._update(ids, hip_angle[ids])
        self._substep += 1
        return self.torque.copy()

    def power(self, hip_velocity: np.ndarray) -> np.ndarray:
        """Exo mechanical power per side (N, 2) (R, L): ``P_k = tau_k * qdot_hip_flexion_k``;
        positive = assistive (the exo does work on the human)."""
        return self.torque * hip_velocity

    def history(self) -> np.ndarray:
        """Past exo torques (N, 2, n_short + n_long): side-major (R, L), newest first, at the
        lags ``history_lags_s``."""
        slots = (self._count[:, None] - self.history_lags[None, :]) % self._hist.shape[1]
        return np.take_along_axis(self._hist, slots[:, :, None], axis=1).transpose(0, 2, 1)

    # ------------------------------------------------------------------ internals
    def _update(self, ids, raw: np.ndarray) -> None:
        theta = self.alpha * raw + (1.0 - self.alpha) * self.theta[ids]
        self.theta[ids] = theta
        count = self._count[ids] + 1
        self._count[ids] = count
        rows = np.arange(self.num_sims)[ids]
        self._u[rows, count % self._u.shape[1]] = self._signal(theta[:, 0], theta[:, 1])
        torque = self._delayed_torque(ids)
        self.torque[ids] = torque
        self._hist[rows, count % self._hist.shape[1]] = torque

    def _delayed_torque(self, ids) -> np.ndarray:
        rows = np.arange(self.num_sims)[ids]
        slot = (self._count[rows] - self.delay_steps[rows]) % self._u.shape[1]
        u_delayed = self._u[rows, slot]
        return self.kappa[rows, None] * u_delayed[:, None] * SIDE_SIGN

    def _ids(self, ids) -> np.ndarray:
        ids = np.asarray(ids)
        if ids.dtype == bool:
            if ids.shape != (self.num_sims,):
                raise ValueError(f"boolean ids have shape {ids.shape}; expected ({self.num_sims},)")
            return np.flatnonzero(ids)
        ids = ids.astype(np.int64).reshape(-1)
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_sims):
            raise ValueError(f"sim ids {ids} out of range; allowed: 0 .. {self.num_sims - 1}")
        return ids
