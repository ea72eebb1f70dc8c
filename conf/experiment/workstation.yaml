# @package _global_
# Workstation recipe (issue 12; docs/walking.md has the measurements behind each choice): learn
# to walk on a 2-core machine with the tricks of REFERENCE sec. 14. Departures from the paper:
# - virtual root assistance (assist=root_spring): a stiff vertical spring (10 kN/m), a pelvis
#   orientation spring, a lateral spring and a forward velocity servo, with no fade within an
#   episode, decayed across training (x0.8 once the mean episode exceeds 0.7 of the horizon,
#   at least 20 iterations apart). Measured (docs/walking.md): without support the
#   zero-residual body falls in ~1 s (ideal torques too: the PD alone neither carries the
#   weight nor propels it); with orientation support only it still sinks in ~1.2 s; a 3 kN/m
#   vertical spring lets it hang just above the fall height with both feet dragging; at
#   10 kN/m it stays at 0.9 m, steps and completes gait cycles, so the step, velocity and head
#   terms carry information from the first iteration. The forward velocity servo stays: without
#   it the supported body stands still, and exp(-10 x^2) of a 1 m/s speed error is flat (5e-5),
#   so there is nothing to learn from; with it the early muscle-driven body is pushed along
#   with its feet dragging (no gait cycle, so r_head = r_sway = 1) until the MCN and PoseNet
#   learn to step. With a stiff vertical spring nobody falls, so survival alone let the
#   assist decay every 20 iterations while the velocity reward fell from 0.8 to 0.13 (run
#   "main" before 10:40, docs/walking.md): the decay also waits for r_vel >= 0.5;
# - smaller, more frequent PPO batches with more epochs and a higher learning rate;
# - less exploration noise (log-std 0.2 on the legs, the successor code's start value);
# - 20 s episodes (the acceptance horizon) and an earlier widening of the gait parameters;
# - 3x256 PoseNet/critic (faster updates on 2 cores);
# - adaptive start phases (from iteration 1698; 20 bins from 1910): more episodes start in the phase bins whose
#   episodes end early. Unassisted, the walker fell within 0.9 s from every start in early swing
#   (phases 0.1-0.2 and 0.6-0.7: a reference pose the policy never meets while walking, as it
#   walks ~0.1 cycle behind the reference) while it walked 20 s from the others.
defaults:
  - override /assist: workstation  # root_spring with this recipe's gains and schedule
  - override /exo: none
experiment_name: workstation
iterations: 20000
checkpoint_every: 10
env:
  num_envs: 64
  horizon_s: 20.0
  gait_spread_iters: [100, 500]
  phase0_sampler:
    sampling: adaptive
    bins: 20  # 0.05 wide: the failing starts (0.10-0.15, 0.60-0.65 at iteration 1900) get their own bins
ppo:
  lr: 1.0e-4
  lr_final: 5.0e-5
  lr_decay_iters: 5000
  frames_per_batch: 4096
  minibatch_size: 512
  epochs: 6
  log_std: 0.2
  log_std_upper_body: -0.3
  hidden: [256, 256, 256]
mcn:
  minibatch_size: 512
