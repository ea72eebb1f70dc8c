# Primary config of `python train.py`: train a gait data generator (PoseNet PPO + MCN).
# Every group below is swappable on the command line, e.g.
#   python train.py reward=hei pathology=crouch exo=gems logger=wandb
# The typed schema (exoplore/config.py: TrainConfig) comes first, so a typo in a key or a
# wrong type fails at composition; ranges are checked before any work starts. It is also the one
# place of every default (env.*, model.*, ppo.*, mcn.*, seed, iterations, ...): override any key,
# e.g. env.pd_damping=tracking ppo.lr=1e-4.
defaults:
  - train_schema
  - exo: gems
  - reward: hei
  - mee: alpha_beta
  - pathology: healthy
  - assist: none
  - balance: none
  - logger: csv
  - collector: local               # where the env steps run: local | processes | ray
  - hydra/default                  # run/sweep dirs: conf/hydra/default.yaml
  - _self_
  - optional experiment: null

hydra:
  help:
    app_name: train.py
    header: |
      train.py: train a gait data generator (PoseNet PPO + MCN) for the Exo-plore pipeline.
      Writes checkpoints and generator.pt into the run dir; resume with resume=<run dir>.
      Quick looks: experiment=smoke (seconds), experiment=quick (a short local run).
    footer: |
      Groups used by train.py: exo reward mee pathology assist balance logger collector experiment
      (surrogate_loss belongs to optimize.py); env, model, ppo and mcn are keys with the schema's
      defaults (exoplore/config.py), e.g. env.num_envs=32 ppo.lr=1e-4. Print the composed config:
      --cfg job. Every key/type/range is checked at start-up (exoplore/config.py).
  sweep:                # conf/hydra/default.yaml's dirs; job dirs named by their overrides
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    config:
      override_dirname:
        kv_sep: "="
        item_sep: ","
        exclude_keys: [seed, logger, resume]
