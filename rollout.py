"""Roll an exported gait data generator out: ``python rollout.py generator=PATH [stride=.. cadence=..
kappa=.. delay=..]`` or ``samples='[{stride: 1.0, cadence: 1.0}, ...]'``; ``video.enabled=true`` adds a
video. Writes trajectories, measures.csv, figures and summary.json into the Hydra run directory
(see exoplore/eval_apps.py). Inputs outside the generator's training ranges fail unless
``allow_extrapolation=true``; a bad input is one line ``error: ...`` (exoplore/cli.py).
"""

from exoplore.analysis.video import use_offscreen_gl

use_offscreen_gl()  # before anything imports mujoco: it reads MUJOCO_GL once

import hydra  # noqa: E402
from hydra.core.hydra_config import HydraConfig  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

import exoplore.eval_config  # noqa: E402,F401  (stores rollout_schema)
from exoplore.cli import launch, run_checked  # noqa: E402


@hydra.main(config_path="conf", config_name="rollout", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from exoplore.eval_apps import check_rollout, run_rollout

    out = HydraConfig.get().runtime.output_dir
    run_checked(lambda: check_rollout(cfg), lambda plan: run_rollout(cfg, out, plan=plan))


if __name__ == "__main__":
    launch(main, __file__, "rollout", "exoplore.eval_apps:check_rollout")
