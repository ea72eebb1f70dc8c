# Primary config of `python rollout.py`: deterministic rollouts of an exported gait data generator.
#   python rollout.py      # the shipped generator (models/healthy_noexo), its figures and a video
#   python rollout.py generator=outputs/DATE/TIME/generator.pt stride_ratio=1.0 cadence_ratio=1.0 kappa=10 delay=0.2
#   python rollout.py generator=... 'samples=[{stride_ratio: 0.9, cadence_ratio: 1.0}, {stride_ratio: 1.1, cadence_ratio: 1.1, kappa: 5}]'
# The training groups below describe the simulation; by default (config_from_generator) the ones
# stored in the generator at training time are used instead, so the rollout matches training.
defaults:
  - rollout_schema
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
  - hydra/default                  # run/sweep dirs: conf/hydra/default.yaml
  - rollout_options/paper@rollout  # rollout.* cycle window: conf/rollout_options/paper.yaml
  - _self_

generator: models/healthy_noexo/generator.pt  # an exported generator (a training run's generator.pt)
config_from_generator: true
groups_from_app: []         # e.g. [mee] with mee=umberger2010: CoT in J/kg/m from another metabolic model
stride_ratio: 1.0            # x 1.34 m stride; step length = 0.67 m x ratio
cadence_ratio: 1.0           # x 1/1.1 s cycle; step frequency = 1.82 steps/s x ratio
kappa: 0.0                   # exo gain (N m)
delay: 0.0                   # exo delay (s)
severity: null               # pathology severity; null = the pathology group's sampler
allow_extrapolation: false   # inputs outside the generator's training ranges: a warning, not an error
samples: null                # list of {stride_ratio, cadence_ratio, kappa, delay, severity}; overrides the above

figures: true
human_data: opensim_subject01  # validation reference: opensim_subject01 | schreiber2019 (exoplore/data/human/README.md)
video:
  enabled: true              # offscreen (MUJOCO_GL=egl); video.enabled=false skips it
  sample: 0
  format: mp4                # mp4 | gif
  fps: 25
  width: 640
  height: 480
  max_seconds: null
  distance: 3.5
  azimuth: 90.0
  elevation: -10.0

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
