# Primary config of optimize.py: fit the CoT surrogate, then optimise (kappa, dt) across speeds.
# Defaults follow the paper's optimiser table (docs/method.md sec. 13); lambda_1/lambda_2/speeds are ours.
defaults:
  - optimize_schema                # typed keys (exoplore/apps/optimize.py)
  - surrogate_loss: huber        # huber (paper) | mse | pseudo_huber | cauchy
  - hydra/default                  # run/sweep dirs: conf/hydra/default.yaml
  - _self_

dataset:
  path: ???                      # directory written by sample.py, or "synthetic" (stand-in landscape)
  synthetic:                     # only used when path=synthetic
    n_samples: 20000
    seed: 42
    noise: 0.02
    outlier_fraction: 0.02
    nan_fraction: 0.01

surrogate:
  hidden: [256, 256]
  activations: [gelu, tanh]      # one per hidden layer (impl: GELU then Tanh)
  target: cot                    # cot (paper) | log_cot: fit log CoT, so relative effects weigh alike at every gait
  epochs: 10000                  # paper: 1e4 full-batch epochs (GPU); on CPU use fewer or minibatches
  lr_init: 0.1
  lr_end: 5.0e-4
  schedule: exponential          # exponential: lr_init*(lr_end/lr_init)^(t/T) | cosine
  batch_size: null               # null = full batch (paper)
  val_fraction: 0.1
  patience: 2000                 # epochs without a better validation loss before stopping
  eval_every: 10
  lambda_grad: 5.0e-2            # in standardised units of inputs and CoT
  lambda_l1: 5.0e-4
  lambda_l2: 5.0e-4
  seed: ${seed}
  device: auto                   # cuda when available

optimizer:                       # slsqp | trust-constr | adam (any kwarg of exoplore.optimize.optimizers)
  name: slsqp
  n_starts: 8                    # impl uses 256 for adam
  seed: ${seed}

speeds:                          # M = 16 target speeds [m/s]: {start, stop, num} or a list
  start: 0.6
  stop: 1.5
  num: 16
gait: free                       # free: stride & cadence optimised under stride*cadence*1.34/1.1 = v
conditions: {}                   # fixed non-control inputs of the surrogate, e.g. +conditions.severity=0.2
# The objective's CoT term is divided by the dataset's median CoT, so both lambdas are fractions
# of a typical CoT: lambda_1 = 0.01 asks a full-range gain to save > 1% (objective.py docstring).
lambda_1: 0.01                   # |kappa| / (kappa box width, 21 Nm) per speed
lambda_2: 0.05                   # speed-to-speed jumps of kappa and dt over their box widths

check_landscape: []             # exo_landscape.csv files of report.py (rollouts at fixed gaits): the
                                 #   surrogate's CoT change vs theirs -> surrogate_vs_direct.csv|png
figure:
  speed: 1.0                     # landscape panels at this speed [m/s]
  speed_tol: 0.05                # raw-data panel: samples within this many m/s
  lambda_grads: [0.1, 0.01]      # extra surrogates for the landscape / optimum figure (paper Fig. 8)
  grid: 41

seed: 0
torch_threads: 1

hydra:
  help:
    app_name: optimize.py
    header: |
      optimize.py: fit an MLP surrogate of CoT to a sample.py dataset, then minimise it for the
      exo gain kappa (N m) and delay (s), and the gait, at each walking speed (paper Alg. 3;
      docs/method.md sec. 13). Writes optimum.csv, surrogate.pt, the landscape and optimum-vs-speed
      figures with their CSVs, raw_exo_effect.csv (the exo's effect read from the samples without
      the surrogate) and summary.json into the run dir.
    footer: |
      Examples:
        python optimize.py dataset.path=outputs/DATE/TIME/dataset surrogate.epochs=2000
        python optimize.py dataset.path=synthetic surrogate.epochs=300      # a stand-in landscape: seconds
        python optimize.py dataset.path=outputs/DATE/TIME/dataset surrogate.target=log_cot gait=fixed
        python optimize.py dataset.path=outputs/DATE/TIME/dataset surrogate_loss=mse optimizer.name=adam optimizer.n_starts=256
        python optimize.py dataset.path=outputs/DATE/TIME/dataset 'speeds=[0.8,1.0,1.2]' +conditions.severity=0.2   # a pathology dataset
        python optimize.py dataset.path=outputs/DATE/TIME/dataset 'check_landscape=[outputs/DATE/TIME-report/exo_landscape.csv]'
      The CoT keeps the dataset's unit (the metabolic model sample.py simulated; summary.json's
      cot_unit names it). Print the composed config: --cfg job.
