# Primary config of optimize.py: fit the CoT surrogate, then optimise (kappa, dt) across speeds.
# Defaults follow the paper's optimiser table (docs/method.md sec. 13); lambda_1/lambda_2/speeds are
# ours. The keys, their defaults and what they mean are the schema's (exoplore/apps/optimize.py
# OptimizeAppConfig, exoplore/apps/fitting.py SurrogateSchema and CommonSchema).
defaults:
  - optimize_schema                # typed keys (exoplore/apps/optimize.py)
  - surrogate_loss: huber        # huber (paper) | mse | pseudo_huber | cauchy
  - hydra/default                  # run/sweep dirs: conf/hydra/default.yaml
  - _self_

dataset:
  path: ???                      # directory written by sample.py, or "synthetic" (stand-in landscape)
surrogate:
  seed: ${seed}
optimizer:                       # slsqp | trust-constr | adam (any kwarg of exoplore.optimize.optimizers)
  seed: ${seed}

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
