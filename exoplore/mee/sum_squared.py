"""Effort proxy: ``sum_i w_i a_i^2`` with ``w_i = 1`` or the muscle mass (``mass_weighted``)."""

from __future__ import annotations

from collections.abc import Mapping

import torch

from exoplore.mee.base import ACTIVATION, METABOLIC_MODELS, MetabolicModel
from exoplore.sim.muscle_geometry import MuscleTable


@METABOLIC_MODELS.register("sum_squared")
class SumSquaredMEE(MetabolicModel):
    in_keys = (ACTIVATION,)
    physical = False  # not joules: only the shape of a CoT curve means something

    def __init__(self, muscles: MuscleTable, mass_weighted: bool = False) -> None:
        super().__init__(muscles)
        self.mass_weighted = bool(mass_weighted)

    def per_muscle(self, state: Mapping[str, torch.Tensor]) -> torch.Tensor:
        a2 = torch.square(self.read(state, ACTIVATION))
        return a2 * self.mass.to(a2) if self.mass_weighted else a2
