"""Gait events of N simulations, updated once per control step (numpy, batched).

Inputs per step (world frame, x forward, y left, z up; side order (R, L)):
``t`` (N,) time since reset, ``foot_pos`` (N, 2, 3) heel (calcaneus) positions, ``contact``
(N, 2) bool foot-ground contact, ``com_x`` (N,) forward position of the body, ``heading``
(N, 2) unit forward direction of the root in the ground plane, ``step_length`` (N,) the
commanded step length.

Definitions (ours where the paper is silent):

- heel strike of foot k: a rising edge of its contact, at least ``min_interval`` after the
  previous strike of that foot (:class:`exoplore.sim.heel_strikes.HeelStrikeDetector`); the
  contact state at reset only initialises the detector;
- ``foot_target`` of a foot: the other (stance) heel + ``step_length`` along the heading and
  ``step_width`` (the lateral distance between the heels) sideways, to the left for the left
  foot, at the stance heel's height; at a strike the striking heel and its target are latched
  into ``foot_pos``/``foot_target`` (the step reward's h and h_des) and held until the next
  strike;
- ``step_length`` at a strike: the distance from the other heel to the striking heel along
  the heading, held until the next strike;
- ``step_error`` at a strike: |striking heel - its target| along the heading and sideways,
  held until the next strike; (0, 0) before the episode's first strike;
- ``forward_velocity`` / ``lateral_velocity``: the mean COM velocity along / across the heading
  over the last gait cycle, i.e. between the strike two strikes ago and this one (two steps,
  one full cycle); before that, over the time since reset (floored at ``min_elapsed``);
- ``cycle_complete``: a full cycle (three strikes) has been seen since reset;
- ``cycle_count``: right heel strikes since reset.
"""

from __future__ import annotations

import numpy as np

from exoplore.sim.heel_strikes import HeelStrikeDetector

LATERAL_SIGN = np.array([-1.0, 1.0])  # right foot sits at -y, left at +y


def foot_targets(
    foot_pos: np.ndarray, heading: np.ndarray, step_length: np.ndarray, step_width: float
) -> np.ndarray:
    """Target heel position (N, 2, 3) of each foot from the other (stance) heel."""
    forward = np.concatenate([heading, np.zeros_like(heading[:, :1])], axis=1)  # (N, 3)
    left = np.stack([-heading[:, 1], heading[:, 0], np.zeros_like(heading[:, 0])], axis=1)
    stance = foot_pos[:, ::-1]  # other foot
    offset = (
        step_length[:, None, None] * forward[:, None, :]
        + step_width * LATERAL_SIGN[None, :, None] * left[:, None, :]
    )
    target = stance + offset
    target[..., 2] = stance[..., 2]
    return target


class GaitEvents:
    def __init__(
        self, num_sims: int, step_width: float, min_interval: float = 0.3, min_elapsed: float = 0.02
    ) -> None:
        if num_sims < 1:
            raise ValueError(f"num_sims={num_sims!r} is not allowed; allowed: >= 1")
        n = self.n = int(num_sims)
        self.step_width = float(step_width)
        self.min_elapsed = float(min_elapsed)
        self.detectors = [HeelStrikeDetector(min_interval), HeelStrikeDetector(min_interval)]
        self.foot_pos = np.zeros((n, 3))
        self.foot_target = np.zeros((n, 3))
        self.step_length = np.zeros(n)
        self.step_error = np.zeros((n, 2))
        self.cycle_count = np.zeros(n, dtype=np.int64)
        self.forward_velocity = np.zeros(n)
        self.lateral_velocity = np.zeros(n)
        # last three strikes (any foot): time and COM (x, y), newest in column 0
        self._strike_t = np.full((n, 3), np.nan)
        self._strike_x = np.full((n, 3, 2), np.nan)
        self._t0 = np.zeros(n)
        self._x0 = np.zeros((n, 2))

    def reset(
        self,
        ids: np.ndarray,
        t: np.ndarray,
        foot_pos: np.ndarray,
        com_x: np.ndarray,
        heading: np.ndarray,
        step_length: np.ndarray,
        forward_velocity: np.ndarray,
    ) -> None:
        """Restart sims ``ids``; arrays are for those sims only. Until the first strike the
        latched step quantities are the current heel and the target from the other heel."""
        mask = np.zeros(self.n, bool)
        mask[ids] = True
        for det in self.detectors:
            det.reset(mask)
        target = foot_targets(foot_pos, heading, step_length, self.step_width)
        self.foot_pos[ids] = foot_pos[:, 0]
        self.foot_target[ids] = target[:, 0]
        self.step_length[ids] = step_length
        self.step_error[ids] = 0.0
        self.cycle_count[ids] = 0
        self.forward_velocity[ids] = forward_velocity
        self.lateral_velocity[ids] = 0.0
        self._strike_t[ids] = np.nan
        self._strike_x[ids] = np.nan
        self._t0[ids] = t
        self._x0[ids] = _plane(com_x)

    def update(
        self,
        t: np.ndarray,
        foot_pos: np.ndarray,
        contact: np.ndarray,
        com_x: np.ndarray,
        heading: np.ndarray,
        step_length: np.ndarray,
    ) -> dict[str, np.ndarray]:
        strike = np.stack(
            [det.update(contact[:, k].copy(), t) for k, det in enumerate(self.detectors)], axis=1
        )
        target = foot_targets(foot_pos, heading, step_length, self.step_width)
        any_strike = strike.any(axis=1)
        if any_strike.any():
            # if both feet strike in the same step (rare), the right one is latched
            side = np.where(strike[:, 0], 0, 1)
            rows = np.flatnonzero(any_strike)
            s = side[rows]
            self.foot_pos[rows] = foot_pos[rows, s]
            self.foot_target[rows] = target[rows, s]
            d = foot_pos[rows, s, :2] - foot_pos[rows, 1 - s, :2]
            self.step_length[rows] = (d * heading[rows]).sum(axis=1)
            miss = self.foot_pos[rows, :2] - self.foot_target[rows, :2]
            self.step_error[rows] = np.abs(_along_across(miss, heading[rows]))
            self._strike_t[rows, 1:] = self._strike_t[rows, :-1]
            self._strike_x[rows, 1:] = self._strike_x[rows, :-1]
            self._strike_t[rows, 0] = t[rows]
            self._strike_x[rows, 0] = _plane(com_x)[rows]
        self.cycle_count += strike[:, 0]
        complete = self.cycle_complete()
        full = complete & any_strike
        since_reset = ~complete
        if full.any():
            dt = self._strike_t[full, 0] - self._strike_t[full, 2]
            v = (self._strike_x[full, 0] - self._strike_x[full, 2]) / dt[:, None]
            self.forward_velocity[full], self.lateral_velocity[full] = _along_across(v, heading[full]).T
        if since_reset.any():
            elapsed = np.maximum(t[since_reset] - self._t0[since_reset], self.min_elapsed)
            v = (_plane(com_x)[since_reset] - self._x0[since_reset]) / elapsed[:, None]
            fwd, lat = _along_across(v, heading[since_reset]).T
            self.forward_velocity[since_reset] = fwd
            # a 1-D com_x carries no lateral position (callers that give x only)
            self.lateral_velocity[since_reset] = lat if np.ndim(com_x) == 2 else 0.0
        return {
            "heel_strike": strike,
            "foot_pos": self.foot_pos.copy(),
            "foot_target": self.foot_target.copy(),
            "step_length": self.step_length.copy(),
            "step_error": self.step_error.copy(),
            "forward_velocity": self.forward_velocity.copy(),
            "lateral_velocity": self.lateral_velocity.copy(),
            "cycle_count": self.cycle_count.copy(),
            "cycle_complete": complete,
            "next_foot_target": target,
        }

    def cycle_complete(self) -> np.ndarray:
        """(N,) bool: three strikes (one full gait cycle) since reset."""
        return np.isfinite(self._strike_t[:, 2])


def _plane(com: np.ndarray) -> np.ndarray:
    """(N,) forward positions or (N, 2) ground-plane positions -> (N, 2)."""
    com = np.asarray(com, dtype=float)
    return np.stack([com, np.zeros_like(com)], axis=1) if com.ndim == 1 else com[:, :2]


def _along_across(v: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """(N, 2) ground-plane vectors -> (N, 2) components along the heading and to its left."""
    return np.stack([(v * heading).sum(1), heading[:, 0] * v[:, 1] - heading[:, 1] * v[:, 0]], axis=1)
