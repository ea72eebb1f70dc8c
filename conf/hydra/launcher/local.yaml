# Local sweeps: Hydra's joblib launcher (loky worker processes), one job per worker.
#   python train.py -m hydra/launcher=local seed=0,1,2,3 torch_threads=1 env.physics_threads=1 update_threads=1
# Core rule: n_jobs x max(env.physics_threads, update_threads) <= cores (the physics threads
# include the main thread; the update runs between collections). A launcher cannot set the
# app's config, so with n_jobs > 1 pass `torch_threads=1 env.physics_threads=1 update_threads=1`
# (launchers/*.sh do). Override the width per call: hydra.launcher.n_jobs=8.
# The target is Hydra's JoblibLauncher with a contained task (hydra_plugins/exoplore_launchers, exoplore/apps/launchers.py): a job
# that fails (also by `SystemExit`, e.g. a config error) is marked FAILED in its job_status.json
# and the other jobs run to the end; the sweep then exits 1 (0 when every job succeeded).
defaults:
  - joblib

_target_: hydra_plugins.exoplore_launchers.LocalJoblibLauncher
n_jobs: 2
backend: loky      # the joblib plugin always uses loky (threads are incompatible with Hydra)
prefer: processes
verbose: 0
