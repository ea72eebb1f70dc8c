# Batched gait environment (docs/method.md sec. 3): 500 Hz physics, 50 Hz control, 40 s episodes.
num_envs: 64
sim_hz: 500
control_hz: 50
horizon_s: 40.0
fall_height: 0.7
physics_threads: auto  # MuJoCo batch threads: auto = one per core of this machine
physics_backend: mujoco  # mujoco (mujoco.batch, CPU) or warp (MuJoCo Warp, the warp extra; docs/gpu.md)
physics_device: auto     # warp: auto (a GPU if Warp sees one, else cpu), cpu, cuda[:i]
# Gait-parameter ranges (also sample.py's default design box: conf/sample.yaml bounds).
stride_ratio: [0.2, 1.4]
cadence_ratio: [0.7, 1.4]
action_scale: 0.04
phase_scale: 0.001
# Stable-PD damping: absolute = Kv damps the joint velocity (the authors' implementation);
# tracking = Kv damps the velocity error against the reference gait's velocity (Tan et al. 2011's
# form; a departure from the authors that removes the PD's lag behind a moving target).
pd_damping: absolute
# Phase-based mirroring of the MCN (the authors'): in the second half of the cycle its input
# (A, tau) is mirrored and its activations mirrored back, so it sees each half cycle in one frame,
# like the policy; false evaluates it in one frame for the whole cycle (docs/method.md sec. 10).
mirror_mcn: true
# Curriculum (impl): gait parameters widen from the range means to uniform over these iterations.
gait_spread_iters: [500, 2000]
# Start phase of each episode: uniform over [0, 1) (paper), or adaptive: more starts in the phase
# bins whose episodes end early (the pathology severity sampler's rule; exoplore/config.py).
phase0_sampler:
  sampling: uniform
  bins: 10
  temperature: 1.0
  uniform_mix: 0.2
  ema: 0.1
