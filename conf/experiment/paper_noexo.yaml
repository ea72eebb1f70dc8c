# @package _global_
# Paper scale without the exoskeleton (impl: 10,005 PPO iterations of 8192 control steps, ~8.2e7
# steps): the generators of the MEE (alpha, beta) search and the unassisted baselines. The
# iterations are the schema's (exoplore/config.py TrainConfig, the paper's training).
#   python train.py experiment=paper_noexo            (cost: docs/reproducing.md)
defaults:
  - override /exo: none

experiment_name: paper_noexo
