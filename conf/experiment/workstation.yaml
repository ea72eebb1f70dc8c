# @package _global_
# Workstation recipe: learn to walk on a 2-core machine (docs/training.md sec. 2 says what each
# setting does and where it was measured; docs/method.md sec. 16 the published tricks it uses).
# Departures from the paper:
# - virtual root assistance (assist=workstation, conf/assist/workstation.yaml): a stiff vertical
#   spring (10 kN/m), a pelvis orientation spring, a lateral spring and a forward velocity servo,
#   with no fade within an episode, decayed across training (x0.8 once the mean episode exceeds
#   0.7 of the horizon, at least 20 iterations apart, and only while the velocity reward averaged
#   over iterations stays >= 0.5), switched off once weak. The vertical spring keeps the untrained
#   body up, so that it steps and completes gait cycles and the step, velocity and head terms
#   carry information from the first iteration; the forward servo moves it along (without it the
#   supported body stands still, and exp(-10 x^2) of a 1 m/s speed error is flat, 5e-5). The
#   velocity condition is there because with a stiff vertical spring nobody falls, so survival
#   alone says nothing about what the policy has learnt;
# - smaller, more frequent PPO batches with more epochs and a higher learning rate;
# - less exploration noise (log-std 0.2 on the legs, the start value of the authors' successor code);
# - 20 s episodes (the acceptance horizon) and an earlier widening of the gait parameters;
# - 3x256 PoseNet/critic (faster updates on 2 cores);
# - adaptive start phases: more episodes start in the phase bins whose episodes end early
#   (uniform once every bin lasts as long).
defaults:
  - override /assist: workstation  # root_spring with this recipe's gains and schedule
  - override /exo: none
experiment_name: workstation
iterations: 20000
checkpoint_every: 10
env:
  horizon_s: 20.0
  gait_spread_iters: [100, 500]
  phase0_sampler:
    sampling: adaptive
    bins: 20  # 0.05 wide: each early-swing window (0.10-0.15, 0.60-0.65) is a bin of its own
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
