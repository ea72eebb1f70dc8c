"""Umberger, Gerritsen & Martin (2003) with Umberger (2010)'s lengthening heat: rate in W.

Per muscle, in W/kg then times the mass m (slow-twitch fraction r, fast %FT = 100 (1 - r);
lengths normalised by L0, velocity vbar = v / L0 in L0/s, shortening negative):

- A = u if u > a else (u + a) / 2
- activation + maintenance  h_AM = S A^0.6 (128 (1 - r) + 25), times (0.4 + 0.6 f_L(l)) if l > 1
- shortening (vbar <= 0)    h_SL = S A^2 (r min(100, -a_ST vbar) - (1 - r) a_FT vbar)
  with a_ST = 100 / V_ST, a_FT = 153 / V_FT, V_FT = vmax, V_ST = vmax / 2.5 (L0/s)
- lengthening (vbar > 0)    h_SL = S A (lengthening_factor a_ST vbar), factor 0.3 (2010; 4 in 2003)
- h_SL times f_L(l) if l > 1
- mechanical work           w = -F_CE v / m for shortening (0 for lengthening unless
  ``include_negative_work``)
- heat h_AM + h_SL floored at ``min_heat_rate`` = 1 W/kg (Umberger 2003, p. 104)
- rate = m (heat + w);   S = ``aerobic_factor`` (1.5 for aerobic activity such as walking)
"""

from __future__ import annotations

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


@METABOLIC_MODELS.register("umberger2010")
class Umberger2010MEE(MetabolicModel):
    in_keys = (ACTIVATION, EXCITATION, FIBER_LENGTH, FIBER_VELOCITY, ACTIVE_FORCE)

    def __init__(
        self,
        muscles: MuscleTable,
        aerobic_factor: float = 1.5,
        lengthening_factor: float = 0.3,
        max_slow_shortening_heat: float = 100.0,
        min_heat_rate: float = 1.0,
        include_negative_work: bool = False,
    ) -> None:
        super().__init__(muscles)
        check_nonneg(
            "mee",
            aerobic_factor=aerobic_factor,
            lengthening_factor=lengthening_factor,
            max_slow_shortening_heat=max_slow_shortening_heat,
            min_heat_rate=min_heat_rate,
        )
        self.aerobic_factor = float(aerobic_factor)
        self.lengthening_factor = float(lengthening_factor)
        self.max_slow_shortening_heat = float(max_slow_shortening_heat)
        self.min_heat_rate = float(min_heat_rate)
        self.include_negative_work = bool(include_negative_work)

    def per_muscle(self, state: Mapping[str, torch.Tensor]) -> torch.Tensor:
        a, u = self.read(state, ACTIVATION), self.read(state, EXCITATION)
        v, f_ce = self.read(state, FIBER_VELOCITY), self.read(state, ACTIVE_FORCE)
        mass, r, l0 = self.mass.to(a), self.slow_twitch.to(a), self.l0.to(a)
        l_norm = self.read(state, FIBER_LENGTH) / l0
        vbar = v / l0
        f_l = active_force_length(l_norm, self.fl_lmin.to(a), self.fl_lmax.to(a))
        long_fibre = l_norm > 1.0
        s = self.aerobic_factor

        big_a = torch.where(u > a, u, 0.5 * (u + a))
        h_am0 = 128.0 * (1.0 - r) + 25.0
        h_am = s * big_a**0.6 * torch.where(long_fibre, 0.4 * h_am0 + 0.6 * h_am0 * f_l, h_am0)

        vmax_fast = self.vmax.to(a)
        alpha_slow = 100.0 / (vmax_fast / 2.5)
        alpha_fast = 153.0 / vmax_fast
        slow = torch.clamp(-alpha_slow * vbar, max=self.max_slow_shortening_heat)
        shortening = s * big_a**2 * (slow * r - alpha_fast * vbar * (1.0 - r))
        lengthening = s * big_a * (self.lengthening_factor * alpha_slow * vbar)
        h_sl = torch.where(vbar <= 0, shortening, lengthening)
        h_sl = torch.where(long_fibre, h_sl * f_l, h_sl)

        work = -f_ce * v
        if not self.include_negative_work:
            work = torch.where(v <= 0, work, torch.zeros_like(work))

        heat = torch.clamp(h_am + h_sl, min=self.min_heat_rate)
        return mass * heat + work
