# @package _global_
# Paper scale with the GEMS hip exoskeleton (impl: 24,005 PPO iterations of 8192 control steps,
# ~2e8 steps): the generators of the HEI / IMR ablations, the surrogate datasets and the
# pathology study.   python train.py experiment=paper_exo pathology=crouch
defaults:
  - override /exo: gems

experiment_name: paper_exo
iterations: 24005
