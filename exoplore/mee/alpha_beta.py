"""The paper's model: ``dMEE/dt = sum_i m_i^alpha a_i^beta`` (own units; (1.5, 1.0) chosen by PWS)."""

from __future__ import annotations

from collections.abc import Mapping

import torch

from exoplore.mee.base import ACTIVATION, METABOLIC_MODELS, MetabolicModel, check_nonneg
from exoplore.sim.muscle_geometry import MuscleTable


@METABOLIC_MODELS.register("alpha_beta")
class AlphaBetaMEE(MetabolicModel):
    in_keys = (ACTIVATION,)
    physical = False  # not joules: only the shape of a CoT curve means something

    def __init__(self, muscles: MuscleTable, alpha: float = 1.5, beta: float = 1.0) -> None:
        super().__init__(muscles)
        check_nonneg("mee", alpha=alpha, beta=beta)
        self.alpha, self.beta = float(alpha), float(beta)

    def per_muscle(self, state: Mapping[str, torch.Tensor]) -> torch.Tensor:
        # clamp: a fractional beta on a slightly negative activation would give NaN
        a = torch.clamp(self.read(state, ACTIVATION), min=0.0)
        return self.mass.to(a) ** self.alpha * a**self.beta
