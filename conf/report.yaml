# Primary config of `python report.py`: gather sweep directories into tables and figures.
#   python report.py sweeps=outputs/experiments/mee_search/train
#   python report.py 'sweeps=[outputs/experiments/hei_ablation/rollout]' 'label_by=[reward]'
# Writes sweep_summary.csv (one row per job: status ok/failed/missing, overrides, final metrics),
# curves/<metric>.png, and whatever the results allow: mee_selection* (PWS per (alpha, beta)),
# optimum_table.csv + optimum_vs_speed.png, hei_vs_speed.png, exo_landscape.csv + .png (CoT change
# vs kappa = 0 over (kappa, delay), mean +- SE over rollout jobs, e.g. one per rollout.phase0);
# report.json lists failed/missing jobs and the tables skipped for lack of results
# (see exoplore/apps/report.py).
defaults:
  - report_schema
  - hydra/default                  # run/sweep dirs: conf/hydra/default.yaml
  - _self_

sweeps: ???              # a sweep dir or a list of them
# The other keys (label_by, metrics: the training curves to draw, figures, v_real), their defaults
# and what they mean are the schema's (exoplore/apps/report.py ReportConfig).

hydra:
  help:
    app_name: report.py
    header: |
      report.py: gather Hydra sweep directories (train.py, rollout.py, pws.py, optimize.py jobs)
      into tables and figures: sweep_summary.csv (one row per job: status, overrides, final
      metrics), training curves, and whatever the jobs' results allow: the MEE (alpha, beta)
      selection, optimum_table.csv, exo_landscape.csv (CoT change against kappa = 0, mean +- SE
      over the jobs, e.g. one per rollout.phase0), the HEI response. Failed and missing jobs are
      listed in report.json, never fatal.
    footer: |
      Examples:
        python report.py sweeps=outputs/example/exo_effect     # rollout.py -m ... rollout.phase0=0.0,0.5
        python report.py 'sweeps=[outputs/experiments/hei_ablation/rollout]' 'label_by=[reward]'
        python report.py sweeps=outputs/experiments/mee_search/train 'metrics=[train/reward,mcn/loss_imr]'
      CoT columns keep the jobs' metabolic-model unit, named beside them (sweep_summary.csv
      cot_min_unit, optimum_table.csv cot_unit, the header of exo_landscape.md). Print the composed
      config: --cfg job.
  run:                   # conf/hydra/default.yaml's, suffixed: a report's dir stands out among the runs
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}-report
