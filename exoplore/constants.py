"""Names and numbers every layer shares: the control and sample keys, the hard input limits and
the exo's unit gain (docs/method.md sec. 1, 3 and 6). Imports nothing from exoplore, so any layer
may import it.

One name per quantity from conf/ through the env's ``info``, the rollouts and the CoT datasets:
``stride_ratio`` (x 1.34 m stride), ``cadence_ratio`` (x 1/1.1 s), ``kappa`` (exo gain, N m),
``delay`` (exo delay, s), ``severity`` (the pathology's severity).
"""

from __future__ import annotations

GAIT_KEYS = ("stride_ratio", "cadence_ratio")  # the commanded gait's two ratios
EXO_KEYS = ("kappa", "delay")  # the exo controller's gain (N m) and delay (s)
CONTROL_KEYS = (*GAIT_KEYS, *EXO_KEYS)  # what a rollout commands and the optimiser chooses
SEVERITY = "severity"
SAMPLE_KEYS = (*CONTROL_KEYS, SEVERITY)  # one rollout sample; the env's info reports these names

# Hard limits of the gait and exo inputs: what the model and actuator can do. Apps refuse values
# beyond them even with allow_extrapolation (exoplore/rollout/ranges.py); training ranges lie inside.
STRIDE_LIMIT = (0.05, 2.0)  # stride ratio (x 1.34 m)
CADENCE_LIMIT = (0.3, 2.0)  # cadence ratio (x 1/1.1 s)
KAPPA_LIMIT = (0.0, 100.0)  # exo gain kappa, N m
DELAY_LIMIT = (0.0, 0.5)  # exo delay, s

# The authors sample a unit gain k in [0, 0.7] and apply K = 30 N m * k (docs/method.md sec. 6);
# configs here carry kappa in N m.
KAPPA_PER_UNIT_GAIN = 30.0  # N m per unit gain

# The paper's training ranges (App. "Simulation parameters"; docs/method.md sec. 3 and 6): the
# default sampling box of sample.py; conf/env/walk.yaml and conf/exo/gems.yaml train on the same.
STRIDE_RANGE = (0.2, 1.4)
CADENCE_RANGE = (0.7, 1.4)
KAPPA_RANGE = (0.0, 21.0)  # N m: unit gain [0, 0.7] x KAPPA_PER_UNIT_GAIN
DELAY_RANGE = (0.0, 0.5)  # s
