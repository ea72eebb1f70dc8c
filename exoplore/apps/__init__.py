"""The apps: what the root scripts (train.py, rollout.py, ...) run after Hydra composes a config.

One module per root script, each with its schema (stored in Hydra's ConfigStore on import), its
checks (the one conversion of the composed config) and ``work(cfg, checked)``, which the root
script hands to :func:`exoplore.apps.cli.task`: :mod:`train`, :mod:`rollout`, :mod:`pws`,
:mod:`sample`, :mod:`optimize`, :mod:`study`, :mod:`report`. Shared by them: :mod:`common`
(component loading, validation, tracker), :mod:`generator` (the generator-driven apps' schema
base, generator and env loader), :mod:`fitting` (the surrogate fit settings of optimize and
study), :mod:`cli` (the task wrapper: the pre-check, one-line errors), :mod:`launchers`
(contained sweep jobs). The top layer: it may import every
other package of exoplore; none imports it.

The root scripts import an app module for its schema, so ``--help`` and a bad command line must
not pay for torch or mujoco: the app modules import them inside the functions that use them.
"""
