# Primary config of `python sample.py`: Latin-hypercube rollouts of a gait data generator -> a CoT
# dataset for optimize.py (paper Algorithm 3, lines 1-5; docs/method.md sec. 13).
#   python sample.py generator=outputs/DATE/TIME/generator.pt n_samples=5000 method=lhs seed=42
#   python sample.py generator=... bounds.kappa=[0,15] env.num_envs=128 env.physics_threads=8
#   python sample.py generator=... dataset_dir=outputs/DATE/TIME/dataset    # resume a killed run
# The training groups below (and the schema's env, model, ppo, mcn) describe the simulation; by
# default (config_from_generator) the ones stored in the generator at training time are used
# instead (env.num_envs / physics_threads stay machine settings from here). A non-healthy
# generator adds bounds.severity (its training range). The keys, their defaults and what they
# mean are the schema's (exoplore/apps/sample.py SampleAppConfig).
defaults:
  - sample_schema
  - exo: gems
  - reward: hei
  - mee: alpha_beta
  - pathology: healthy
  - logger: none
  - optional experiment: null
  - hydra/default                  # run/sweep dirs: conf/hydra/default.yaml
  - _self_

generator: ???               # path of an exported generator (a training run's generator.pt)
# Design box: the paper box, kept once in the env and exo ranges (exoplore/config.py EnvConfig,
# ExoConfig: this config's, not the generator's: those are checked against it, see
# allow_extrapolation). bounds.kappa=[0,15] replaces one range; +bounds.severity=[low,high]
# overrides a pathology's.
bounds:
  stride_ratio: ${env.stride_ratio}    # x 1.34 m stride
  cadence_ratio: ${env.cadence_ratio}  # x 1/1.1 s cycle
  kappa: ${exo.kappa}                # exo gain (N m)
  delay: ${exo.delay}                # exo delay (s)

hydra:
  help:
    app_name: sample.py
    header: |
      sample.py: Latin-hypercube rollouts of a gait data generator over (stride_ratio, cadence_ratio,
      kappa, delay [, severity]) -> a resumable CoT dataset for optimize.py and study.py (paper
      Alg. 3, lines 1-5; docs/method.md sec. 13). Writes the dataset (manifest and one shard per
      batch) and summary.json; a killed run resumes with the same command plus dataset_dir=<its dir>.
    footer: |
      Examples:
        python sample.py generator=models/healthy_gems/generator.pt n_samples=512
        python sample.py generator=models/healthy_gems/generator.pt n_samples=1536 'bounds.delay=[0,0.2]' seed=1
        python sample.py generator=models/healthy_gems/generator.pt n_samples=256 method=grid   # 4^4 grid
        python sample.py generator=models/healthy_gems/generator.pt groups_from_app=[mee] mee=umberger2010   # CoT in J/kg/m
        python sample.py generator=models/healthy_gems/generator.pt dataset_dir=outputs/DATE/TIME/dataset   # resume
      The box defaults to the paper's ranges (env.stride_ratio, env.cadence_ratio, exo.kappa,
      exo.delay) and must lie inside the generator's training ranges (allow_extrapolation=true: a
      warning in the manifest).
      The CoT is in the simulation's metabolic model's unit (J/kg/m for umberger2010 or bhargava2004,
      "<model> units/kg/m" for alpha_beta and sum_squared), named by summary.json's cot_unit.
      Print the composed config: --cfg job.
