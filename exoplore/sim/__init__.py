"""MuJoCo side of exoplore: the human (+ exo) model, muscles, controllers, batched physics.

``build_model`` (model.py) compiles the human and its index tables; ``MuscleAffineMap``
(muscles.py) gives ``tau(a) = A a + b``; ``BatchBackend`` (physics.py) steps N simulations.
"""

from exoplore.sim.model import HumanModel, build_model
from exoplore.sim.muscles import MuscleAffineMap, MuscleForces, MuscleTable, muscle_table
from exoplore.sim.physics import BatchBackend, PhysicsBackend

__all__ = [
    "BatchBackend",
    "HumanModel",
    "MuscleAffineMap",
    "MuscleForces",
    "MuscleTable",
    "PhysicsBackend",
    "build_model",
    "muscle_table",
]
