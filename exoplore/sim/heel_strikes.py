"""Heel strikes from a foot-contact signal: offline over a recorded rollout and online in the env.

A heel strike is a rising edge of the contact signal at least ``min_interval`` after the last
accepted one (closer edges are contact chatter). Here, below both users: the env counts
steps and cycles online (:mod:`exoplore.envs.events`), the rollout segments recorded gait
cycles offline (:mod:`exoplore.rollout.cycles`), and both must agree.
"""

from __future__ import annotations

import numpy as np


def detect_heel_strikes(
    contact: np.ndarray, time: np.ndarray | None = None, min_interval: float = 0.3, threshold: float = 0.5
) -> np.ndarray:
    """Sample indices of heel strikes: rising edges of ``contact`` at least ``min_interval`` apart.

    ``contact`` is a bool array or a float signal (in contact where > ``threshold``). A strike
    needs a preceding no-contact sample, so contact already on at sample 0 is not one. Edges
    closer than ``min_interval`` seconds (samples when ``time`` is None) to the last accepted
    strike are contact chatter and ignored.
    """
    c = np.asarray(contact)
    c = c if c.dtype == np.bool_ else c > threshold
    if c.ndim != 1:
        raise ValueError(f"contact must be 1-D [T], got shape {c.shape}; use HeelStrikeDetector for batches")
    t = np.arange(c.shape[0], dtype=float) if time is None else np.asarray(time, dtype=float)
    if t.shape != c.shape:
        raise ValueError(f"time has shape {t.shape}, contact has {c.shape}")
    edges = np.flatnonzero(c[1:] & ~c[:-1]) + 1
    kept: list[int] = []
    last = -np.inf
    for i in edges:  # greedy refractory filter; a rollout has tens of edges
        if t[i] - last >= min_interval:
            kept.append(int(i))
            last = t[i]
    return np.asarray(kept, dtype=np.int64)


class HeelStrikeDetector:
    """Online, batched version of :func:`detect_heel_strikes` for the env (numpy or torch).

    ``update(contact[N] bool, t)`` returns a bool mask of the simulations whose right heel struck
    at this step; ``reset(mask)`` forgets the history of the given simulations (after env reset
    the first contact sample only initialises the state, it is not a strike).
    """

    def __init__(self, min_interval: float = 0.3) -> None:
        self.min_interval = float(min_interval)
        self._prev = None
        self._last = None
        self._fresh = None

    def reset(self, mask=None) -> None:
        if self._prev is None:
            return
        if mask is None:
            self._fresh[...] = True
            self._last[...] = -np.inf
        else:
            self._fresh[mask] = True
            self._last[mask] = -np.inf

    def update(self, contact, t):
        if self._prev is None:  # first call: allocate state like ``contact`` (array library agnostic)
            self._prev = contact.clone() if hasattr(contact, "clone") else contact.copy()
            self._fresh = contact | True
            self._last = 0.0 * contact - np.inf
        prev = self._prev
        prev[self._fresh] = contact[self._fresh]
        self._fresh[...] = False
        strike = contact & ~prev & (t - self._last >= self.min_interval)
        if hasattr(t, "shape") and getattr(t, "ndim", 0) > 0:
            self._last[strike] = t[strike]
        else:
            self._last[strike] = t
        prev[...] = contact
        return strike
