"""Metabolic energy expenditure models (registered in ``METABOLIC_MODELS``).

``alpha_beta`` is the paper's; ``bhargava2004``, ``umberger2010`` and ``sum_squared`` are
published alternatives. Importing this package registers them and the ``mee`` validator.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from exoplore.config import GROUP_VALIDATORS
from exoplore.mee.alpha_beta import AlphaBetaMEE
from exoplore.mee.base import METABOLIC_MODELS, STATE_KEYS, MetabolicModel
from exoplore.mee.bhargava2004 import Bhargava2004MEE
from exoplore.mee.sum_squared import SumSquaredMEE
from exoplore.mee.umberger2010 import Umberger2010MEE
from exoplore.registry import build, check_options, resolve_factory
from exoplore.sim.muscle_geometry import (
    MuscleTable,
    active_force_length,
    max_isometric_force,
    muscle_geometry,
)


def make_metabolic_model(cfg: Mapping[str, Any] | str, muscles: MuscleTable) -> MetabolicModel:
    """Build the model the ``mee`` group names, for the given muscle table."""
    spec = {"name": cfg} if isinstance(cfg, str) else dict(cfg)
    factory = resolve_factory(METABOLIC_MODELS, spec, "mee")
    check_options(factory, [k for k in spec if k not in ("name", "_target_")], "mee", runtime=("muscles",))
    return build(METABOLIC_MODELS, spec, muscles=muscles)


def validate_mee_config(cfg: Mapping[str, Any]) -> None:
    """Start-up check: names, options and constant ranges, on a one-muscle stand-in table."""
    make_metabolic_model(cfg, MuscleTable.from_arrays([1000.0], [0.1]))


GROUP_VALIDATORS["mee"] = validate_mee_config

__all__ = [
    "METABOLIC_MODELS",
    "MetabolicModel",
    "MuscleTable",
    "STATE_KEYS",
    "AlphaBetaMEE",
    "Bhargava2004MEE",
    "Umberger2010MEE",
    "SumSquaredMEE",
    "make_metabolic_model",
    "validate_mee_config",
    "active_force_length",
    "muscle_geometry",
    "max_isometric_force",
]
