"""The env's torch models as the numpy callables :class:`~exoplore.envs.simulation.GaitSimulation`
calls every substep: built by the factory and given to the simulation at construction.

Each holds its module itself, so a model trained in place (the trainer's MCN step, a loaded
state dict) is what the next substep calls.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch


class MCNActivations:
    """``(A (N, L, M), tau_active (N, L)) -> a (N, M)``: the MCN's activations, float64 numpy."""

    def __init__(self, mcn: torch.nn.Module, device: torch.device | str = "cpu") -> None:
        self.mcn, self.device = mcn, torch.device(device)

    @torch.no_grad()
    def __call__(self, A: np.ndarray, tau_active: np.ndarray) -> np.ndarray:
        a = self.mcn(
            torch.as_tensor(A, dtype=torch.float32, device=self.device),
            torch.as_tensor(tau_active, dtype=torch.float32, device=self.device),
        )
        return a.detach().cpu().double().numpy()


class MetabolicRate:
    """``state -> rate (N,)``: a metabolic model (exoplore.mee) on the muscle-state dict of
    numpy arrays; ``keys`` are the state entries it reads (its ``in_keys``)."""

    def __init__(self, model: torch.nn.Module) -> None:
        self.model = model
        self.keys = tuple(getattr(model, "in_keys", ("activation",))) or ("activation",)

    @torch.no_grad()
    def __call__(self, state: Mapping[str, np.ndarray]) -> np.ndarray:
        rate = self.model({k: torch.as_tensor(v, dtype=torch.float32) for k, v in state.items()})
        return rate.double().numpy()
