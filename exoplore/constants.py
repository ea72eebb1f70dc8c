"""Names and numbers every layer shares: the control and sample keys, the hard input limits and
the exo's unit gain (docs/method.md sec. 1, 3 and 6). Imports nothing from exoplore, so any layer
may import it.

Also the stable-PD gains of the human (:data:`DEFAULT_KP`, the default of ``model.kp``).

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
# default sampling box of sample.py and the defaults of env.stride_ratio, env.cadence_ratio,
# exo.kappa and exo.delay (exoplore/config.py), so training uses the same.
STRIDE_RANGE = (0.2, 1.4)
CADENCE_RANGE = (0.7, 1.4)
KAPPA_RANGE = (0.0, 21.0)  # N m: unit gain [0, 0.7] x KAPPA_PER_UNIT_GAIN
DELAY_RANGE = (0.0, 0.5)  # s

# Stable-PD stiffness per PD DoF (docs/method.md sec. 5, impl; kv = sqrt(2 kp) in code): the default
# of model.kp (exoplore.config.ModelConfig). Keys are fnmatch globs on DoF names, a key without
# glob characters is a prefix; the first match wins (exoplore.sim.stable_pd.gains_by_name).
# "knee_angle_[rl]" names the independent knee DoF only, so the knee/patella DoFs of myolegs that
# equality constraints slave to it ("knee_angle_translation2_r", "knee_angle_beta_rotation1_r",
# ...) keep gain 0. Ours (not in the authors' model): subtalar like the ankle (the authors' ankle
# is a ball joint that includes inversion), light toes, the elbow.
DEFAULT_KP: dict[str, float] = {
    "hip_flexion_*": 250.0,
    "hip_adduction_*": 200.0,  # impl: the authors' hip ball joint "250 50 200" is (flex, rot, add)
    "hip_rotation_*": 50.0,
    "knee_angle_[rl]": 250.0,
    "ankle_angle_*": 250.0,
    "subtalar_angle_*": 250.0,  # ours: like the ankle
    "mtp_angle_*": 50.0,  # ours: light toes
    "lumbar_*": 200.0,
    "arm_flex_*": 100.0,
    "arm_add_*": 100.0,
    "arm_rot_*": 30.0,
    "elbow_flex_*": 30.0,  # ours
}
