# @package hydra
# Run and sweep dirs of every app, in one place: each primary config lists `hydra/default`
# before `_self_`, so its own `hydra:` block still wins (train.py's sweep subdir and --help,
# report.py's run dir). launchers/*.sh set hydra.sweep.dir / hydra.run.dir per stage.
run:
  dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
sweep:
  dir: outputs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
  subdir: ${hydra.job.num}
