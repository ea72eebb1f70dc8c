# Primary config of `python pws.py`: preferred walking speed of a generator (Alg. 2, evalPWS),
# or the MEE (alpha, beta) selection over a training multirun (Alg. 1):
#   python pws.py generator=outputs/DATE/TIME/generator.pt
#   python pws.py select=outputs/multirun/DATE/TIME      # evalPWS per job (into the job dir), then select
# The grid is in env ratios: L = 0.67 m x stride ratio, f = 1.82 steps/s x cadence ratio.
# The keys, their defaults and what they mean are the schema's (exoplore/apps/pws.py PWSAppConfig);
# the simulation groups and keys (env, model, ...) as in rollout.yaml.
defaults:
  - pws_schema
  - exo: gems
  - reward: hei
  - mee: alpha_beta
  - pathology: healthy
  - logger: none
  - optional experiment: null
  - hydra/default                  # run/sweep dirs: conf/hydra/default.yaml
  - _self_

hydra:
  help:
    app_name: pws.py
    header: |
      pws.py: the preferred walking speed (PWS) of a generator, the speed of least CoT over a
      stride x cadence grid of rollouts (paper Alg. 2, evalPWS; docs/method.md sec. 12), or, with
      select=<training multirun>, evalPWS of every job and the MEE (alpha, beta) pair whose PWS is
      closest to the human's v_real (Alg. 1). Writes pws.json, pws_points.csv and the speed-CoT
      figure (or the selection tables) into the run dir; logs the PWS and the least CoT with its unit.
    footer: |
      Examples:
        python pws.py generator=models/healthy_noexo/generator.pt
        python pws.py generator=models/healthy_noexo/generator.pt 'grid.stride_ratio=[0.8,1.0,1.2]' 'grid.cadence_ratio=[0.9,1.0,1.1]'
        python pws.py generator=models/healthy_noexo/generator.pt groups_from_app=[mee] mee=umberger2010   # CoT in J/kg/m
        python pws.py generator=models/healthy_noexo/generator.pt method=quadratic speed_from=measured
        python pws.py generator=models/healthy_noexo/generator.pt 'phases=[0,0.25,0.5,0.75]'   # each point averaged over 4 start phases
        python pws.py select=outputs/multirun/DATE/TIME        # a train.py -m sweep over mee.alpha,mee.beta
      The grid is in ratios of the reference cycle: step length = 0.67 m x stride ratio, step
      frequency = 1.82 steps/s x cadence ratio; an axis is a list or {start, stop, num}. The
      simulation groups are the generator's (config_from_generator=true; groups_from_app=[...] takes
      the named ones from this command line). Print the composed config: --cfg job.
