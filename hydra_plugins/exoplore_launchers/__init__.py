"""Hydra launcher plugins of exoplore: the stock joblib / submitit-SLURM launchers with contained jobs.

Hydra instantiates launchers only from the ``hydra_plugins`` namespace package, so the two thin
subclasses live here; the wrapper itself is :class:`exoplore.apps.launchers.ContainedTask`.
Configs: ``conf/hydra/launcher/local.yaml`` and ``conf/hydra/launcher/slurm.yaml``.
"""

from typing import Any

from hydra_plugins.hydra_joblib_launcher.joblib_launcher import JoblibLauncher
from hydra_plugins.hydra_submitit_launcher.submitit_launcher import SlurmLauncher

from exoplore.apps.launchers import ContainedTask


class LocalJoblibLauncher(JoblibLauncher):
    """Hydra's joblib launcher (loky processes) whose jobs never abort their siblings."""

    def setup(self, *, hydra_context: Any, task_function: Any, config: Any) -> None:
        super().setup(hydra_context=hydra_context, task_function=ContainedTask(task_function), config=config)


class ContainedSlurmLauncher(SlurmLauncher):
    """Hydra's submitit SLURM launcher whose failed jobs come back as FAILED results, not a crash."""

    def setup(self, *, hydra_context: Any, task_function: Any, config: Any) -> None:
        super().setup(hydra_context=hydra_context, task_function=ContainedTask(task_function), config=config)
