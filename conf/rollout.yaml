# Primary config of `python rollout.py`: deterministic rollouts of an exported gait data generator.
#   python rollout.py      # the shipped generator (models/healthy_noexo), its figures and a video
#   python rollout.py generator=outputs/DATE/TIME/generator.pt stride_ratio=1.0 cadence_ratio=1.0 kappa=10 delay=0.2
#   python rollout.py generator=... 'samples=[{stride_ratio: 0.9, cadence_ratio: 1.0}, {stride_ratio: 1.1, cadence_ratio: 1.1, kappa: 5}]'
# The training groups below (and the schema's env, model, ppo, mcn) describe the simulation; by
# default (config_from_generator) the ones stored in the generator at training time are used
# instead, so the rollout matches training. The keys, their defaults and what they mean are the
# schema's (exoplore/apps/rollout.py RolloutAppConfig; rollout.* cycle window: RolloutOptionsConfig).
defaults:
  - rollout_schema
  - exo: gems
  - reward: hei
  - mee: alpha_beta
  - pathology: healthy
  - logger: none
  - optional experiment: null
  - hydra/default                  # run/sweep dirs: conf/hydra/default.yaml
  - _self_

generator: models/healthy_noexo/generator.pt  # an exported generator (a training run's generator.pt)

hydra:
  help:
    app_name: rollout.py
    header: |
      rollout.py: deterministic rollouts of an exported gait data generator (default: the shipped
      models/healthy_noexo) at the gaits and exo settings you give. Writes measures.csv (speed,
      CoT, step length, cadence, exo moment and power per sample), trajectories, gait-cycle figures
      against human data, a video and summary.json into the run dir, and logs one line per sample:
      its speed and its CoT with the unit (measures.csv: cot_unit, cot_per_kg_unit).
    footer: |
      Examples:
        python rollout.py                                       # the shipped walker at the reference gait
        python rollout.py stride_ratio=1.2 cadence_ratio=1.1 video.enabled=false
        python rollout.py generator=models/healthy_gems/generator.pt kappa=16 delay=0   # with the exo
        python rollout.py 'samples=[{stride_ratio: 0.9, cadence_ratio: 1.0}, {stride_ratio: 1.1, cadence_ratio: 1.1}]'   # one batch
        python rollout.py groups_from_app=[mee] mee=umberger2010   # CoT in J/kg/m instead of the walker's alpha_beta units
        python rollout.py -m generator=models/healthy_gems/generator.pt rollout.phase0=0,0.25,0.5,0.75 video.enabled=false \
          'samples=[{stride_ratio: 1.0, cadence_ratio: 1.0}, {stride_ratio: 1.0, cadence_ratio: 1.0, kappa: 16, delay: 0}]'
          # one job per start phase; python report.py sweeps=<its sweep dir> averages the CoT change
          # against kappa = 0 over them (exo_landscape.csv; docs/example_exo_effect.md)
      Inputs: stride_ratio (x 1.34 m stride), cadence_ratio (x 1/1.1 s cycle), kappa (exo gain, N m),
      delay (exo delay, s), severity (pathology); outside the generator's training ranges they fail
      unless allow_extrapolation=true. The simulation groups (env model exo reward mee pathology mcn)
      are the ones stored in the generator (config_from_generator=true); groups_from_app=[...] takes
      the named groups from this command line instead. Print the composed config: --cfg job.
