# Primary config of `python sample.py`: Latin-hypercube rollouts of a gait data generator -> a CoT
# dataset for optimize.py (paper Algorithm 3, lines 1-5; REFERENCE sec. 9).
#   python sample.py generator=outputs/DATE/TIME/generator.pt n_samples=5000 method=lhs seed=42
#   python sample.py generator=... bounds.kappa=[0,15] env.num_envs=128 env.physics_threads=8
#   python sample.py generator=... dataset_dir=outputs/DATE/TIME/dataset    # resume a killed run
# The training groups below describe the simulation; by default (config_from_generator) the ones
# stored in the generator at training time are used instead (env.num_envs / physics_threads stay
# machine settings from here). A non-healthy generator adds bounds.severity (its training range).
defaults:
  - sample_schema
  - env: walk
  - model: myolegs
  - exo: gems
  - reward: hei
  - mee: alpha_beta
  - pathology: healthy
  - ppo: paper
  - mcn: paper
  - logger: none
  - optional experiment: null
  - _self_

generator: ???               # path of an exported generator (a training run's generator.pt)
config_from_generator: true
groups_from_app: []         # e.g. [mee] with mee=umberger2010: CoT in J/kg/m from another metabolic model
n_samples: 5000              # paper: 5k-100k (impl: 100,000)
method: lhs                  # lhs (paper) | grid (n_samples must be k^d)
seed: 42                     # design seed (impl: 42); also seeds the env
bounds:                      # paper box; +bounds.severity=[low,high] overrides a pathology's range
  stride_ratio: [0.2, 1.4]   # x 1.34 m stride
  cadence_ratio: [0.7, 1.4]  # x 1/1.1 s cycle
  kappa: [0.0, 21.0]         # exo gain (N m)
  delay: [0.0, 0.5]          # exo delay (s)
dataset_dir: null            # null: <run dir>/dataset; an existing dataset dir is resumed
allow_extrapolation: false   # bounds beyond the generator's training ranges: a warning (also in the manifest)
speed_column: commanded      # dataset 'speed': commanded (from the ratios, as the optimiser) | measured
progress: true               # tqdm bar over samples

rollout:                     # REFERENCE sec. 8: skip 3 s and 5 cycles, keep 10
  skip_time: 3.0
  skip_cycles: 5
  n_cycles: 10
  extra_cycles: 2
  duration_s: null           # null: skip_time + (skip + keep + extra) cycles of 1.1 s / cadence
  max_duration_dev: 0.2
  drop_last_cycle: false
  min_cycles: 1
  phase0: 0.0
  batch_size: null           # unused here: a batch is env.num_envs samples

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
