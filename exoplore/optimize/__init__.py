"""Exoskeleton optimiser: LHS datasets of CoT, an MLP surrogate, and per-speed optimisation.

Pipeline (paper Algorithm 3): :mod:`lhs` samples the parameter box -> ``sample.py`` rolls out
and :mod:`dataset` stores CoT shards -> :mod:`surrogate` fits the MLP with a registered loss
from :mod:`losses` -> :mod:`objective` builds the multi-speed objective -> a registered
optimiser from :mod:`optimizers` minimises it -> :mod:`figures` draws landscapes and optima.
:mod:`gp` is the exact-GP baseline (optional ``gpytorch``); :mod:`synthetic` is a stand-in
landscape with a known optimum until the gait generator exists. Only the maths lives here: the
apps that run it (sample.py, optimize.py, study.py) are in :mod:`exoplore.apps`.
"""
