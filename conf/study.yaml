# Primary config of study.py: the pathology-severity study (paper Appendix "Optimal exoskeleton gain
# trends in pathological gait"; docs/method.md sec. 14). One CoT dataset per preset and seed, each from
# sample.py with a pathology generator (so it has a severity input):
#   python study.py 'datasets={crouch: [outputs/crouch_s1/dataset, outputs/crouch_s2/dataset], footdrop: [...]}'
# Writes pathology_fits.csv (slope, R^2, CoT CV per preset and seed), pathology_optimal_gain.csv,
# pathology_gain_vs_severity.png, pathology_cv.png and study_summary.json (exoplore/apps/study.py).
defaults:
  - study_schema                   # typed keys (exoplore/apps/study.py)
  - surrogate_loss: huber        # huber (paper) | mse | pseudo_huber | cauchy
  - hydra/default                  # run/sweep dirs: conf/hydra/default.yaml
  - _self_

datasets: ???                    # {preset: [dataset dir of seed 1, seed 2, ...]}
# The keys, their defaults and what they mean are the schema's (exoplore/apps/study.py
# StudyAppConfig; surrogate and optimizer as optimize.yaml's).
surrogate:
  seed: ${seed}
optimizer:
  n_starts: 4
  seed: ${seed}

hydra:
  help:
    app_name: study.py
    header: |
      study.py: the pathology-severity study (paper App. "Optimal exoskeleton gain trends in
      pathological gait"; docs/method.md sec. 14): per preset and seed, a CoT surrogate fitted to a
      sample.py dataset of a pathology generator, the optimal gain (N m) at each severity over
      speeds_kmh, its slope and R^2 against severity, and the CoT's coefficient of variation.
      Writes pathology_fits.csv, pathology_optimal_gain.csv, two figures and study_summary.json.
    footer: |
      Examples:
        python study.py 'datasets={crouch: [outputs/crouch_s1/dataset, outputs/crouch_s2/dataset]}' surrogate.epochs=2000
        python study.py 'datasets={crouch: [DIR1], footdrop: [DIR2]}' severity_axis=raw 'speeds_kmh=[2.0,3.0]'
      Each dataset needs a severity input (sample.py with a non-healthy generator adds it). Print
      the composed config: --cfg job.
