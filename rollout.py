"""Roll an exported gait data generator out: ``python rollout.py generator=PATH
[stride_ratio=.. cadence_ratio=.. kappa=.. delay=..]`` or
``samples='[{stride_ratio: 1.0, cadence_ratio: 1.0}, ...]'``; ``video.enabled=true`` adds a video.
Writes trajectories, measures.csv, figures and summary.json into the Hydra run directory
(see exoplore/apps/rollout.py). Inputs outside the generator's training ranges fail unless
``allow_extrapolation=true``; a bad input is one line ``error: ...`` (exoplore/apps/cli.py).
"""

from exoplore.analysis.video import use_offscreen_gl

use_offscreen_gl()  # before anything imports mujoco: it reads MUJOCO_GL once

from exoplore.apps.cli import task  # noqa: E402
from exoplore.apps.rollout import check_rollout, work  # noqa: E402  (also stores rollout_schema)

main = task(__file__, "rollout", check_rollout, work)

if __name__ == "__main__":
    main()
