# @package _global_
# Workstation recipe (issue 12; docs/walking.md has the measurements behind each choice): learn
# to walk on a 2-core machine with the tricks of REFERENCE sec. 14. Departures from the paper:
# - virtual root assistance (assist=root_spring) on the pelvis orientation (stiff), lateral
#   position and forward velocity, with no vertical spring and no fade within an episode:
#   without support the zero-residual body falls forward in ~1 s (ideal torques too); a
#   vertical spring lets the body hang just above the fall height with both feet dragging
#   (measured), and a spring that fades within the episode lets it fall as soon as it fades,
#   so the across-training decay (x0.8 once episodes exceed 0.7 of the horizon) never starts;
# - smaller, more frequent PPO batches with more epochs and a higher learning rate;
# - less exploration noise (log-std 0.2 on the legs, the successor code's start value);
# - 20 s episodes (the acceptance horizon) and an earlier widening of the gait parameters;
# - 3x256 PoseNet/critic (faster updates on 2 cores).
defaults:
  - override /assist: root_spring
  - override /exo: none
experiment_name: workstation
iterations: 20000
checkpoint_every: 10
env:
  num_envs: 64
  horizon_s: 20.0
  gait_spread_iters: [100, 500]
assist:
  kp_vertical: 0.0
  kp_rotation: 3000.0
  episode_floor: 1.0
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
