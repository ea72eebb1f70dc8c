"""Bhargava, Pandy & Anderson (2004), J Biomech 37:81-88: muscle energy rate in W.

Per muscle of mass m, slow-twitch fraction r, excitation u, activation a (velocity v in m/s,
shortening negative; lengths normalised by L0):

- recruitment:  u_s = r sin(pi u / 2),  u_f = (1 - r)(1 - cos(pi u / 2))
- activation heat   A = m (A_s u_s + A_f u_f)                   A_s = 40,  A_f = 133 W/kg
- maintenance heat  M = m g(l) (M_s u_s + M_f u_f)              M_s = 74,  M_f = 111 W/kg
  with g piecewise linear through (0, .5) (.5, .5) (1, 1) (1.5, 0) (2, 0), flat outside
- shortening heat   S = -alpha v,  alpha = 0.16 F_iso + 0.18 F_CE (v <= 0), 0.157 F_CE (v > 0)
  (F_iso = a f_L(l) F_max, the isometric force at this length; F_CE the active fibre force)
- mechanical work   W = -F_CE v (shortening; lengthening too with ``include_negative_work``)
- heat A + M + S floored at ``min_heat_rate`` W/kg (Umberger 2003, as OpenSim does), and each
  muscle's total floored at 0 with ``forbid_negative_total`` (OpenSim defaults).

The activation-heat decay function of the paper is taken as 1 (Anderson & Pandy 1999; OpenSim).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch

from exoplore.mee.base import (
    ACTIVATION,
    ACTIVE_FORCE,
    EXCITATION,
    FIBER_LENGTH,
    FIBER_VELOCITY,
    METABOLIC_MODELS,
    MetabolicModel,
    check_nonneg,
)
from exoplore.sim.muscle_geometry import MuscleTable, active_force_length


def maintenance_length_dependence(l_norm: torch.Tensor) -> torch.Tensor:
    """Bhargava's g(l): 0.5 up to 0.5 L0, rising to 1 at L0, falling to 0 at 1.5 L0."""
    return torch.where(
        l_norm <= 0.5,
        torch.full_like(l_norm, 0.5),
        torch.where(
            l_norm <= 1.0, l_norm, torch.where(l_norm <= 1.5, 3.0 - 2.0 * l_norm, torch.zeros_like(l_norm))
        ),
    )


@METABOLIC_MODELS.register("bhargava2004")
class Bhargava2004MEE(MetabolicModel):
    in_keys = (ACTIVATION, EXCITATION, FIBER_LENGTH, FIBER_VELOCITY, ACTIVE_FORCE)

    def __init__(
        self,
        muscles: MuscleTable,
        activation_slow: float = 40.0,
        activation_fast: float = 133.0,
        maintenance_slow: float = 74.0,
        maintenance_fast: float = 111.0,
        include_negative_work: bool = True,
        min_heat_rate: float = 1.0,
        forbid_negative_total: bool = True,
    ) -> None:
        super().__init__(muscles)
        check_nonneg(
            "mee",
            activation_slow=activation_slow,
            activation_fast=activation_fast,
            maintenance_slow=maintenance_slow,
            maintenance_fast=maintenance_fast,
            min_heat_rate=min_heat_rate,
        )
        self.a_s, self.a_f = float(activation_slow), float(activation_fast)
        self.m_s, self.m_f = float(maintenance_slow), float(maintenance_fast)
        self.include_negative_work = bool(include_negative_work)
        self.min_heat_rate = float(min_heat_rate)
        self.forbid_negative_total = bool(forbid_negative_total)

    def per_muscle(self, state: Mapping[str, torch.Tensor]) -> torch.Tensor:
        a, u = self.read(state, ACTIVATION), self.read(state, EXCITATION)
        v, f_ce = self.read(state, FIBER_VELOCITY), self.read(state, ACTIVE_FORCE)
        mass, r = self.mass.to(a), self.slow_twitch.to(a)
        l_norm = self.read(state, FIBER_LENGTH) / self.l0.to(a)

        u_slow = r * torch.sin(0.5 * math.pi * u)
        u_fast = (1.0 - r) * (1.0 - torch.cos(0.5 * math.pi * u))
        activation = mass * (self.a_s * u_slow + self.a_f * u_fast)
        maintenance = mass * maintenance_length_dependence(l_norm) * (self.m_s * u_slow + self.m_f * u_fast)

        f_iso = a * active_force_length(l_norm, self.fl_lmin.to(a), self.fl_lmax.to(a)) * self.f_max.to(a)
        shortening_alpha = torch.where(v <= 0, 0.16 * f_iso + 0.18 * f_ce, 0.157 * f_ce)
        shortening = -shortening_alpha * v

        work = -f_ce * v
        if not self.include_negative_work:
            work = torch.clamp(work, min=0.0)

        heat = torch.maximum(activation + maintenance + shortening, self.min_heat_rate * mass)
        total = heat + work
        return torch.clamp(total, min=0.0) if self.forbid_negative_total else total
