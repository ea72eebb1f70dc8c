"""Are two training checkpoints bitwise the same? For refactors that must not change behaviour.

    python tools/compare_checkpoints.py A.pt B.pt

Typical use: two iterations of the same run in the tree before and after a change,
``python train.py experiment=quick iterations=2 checkpoint_every=2 seed=0 logger=none
env.physics_threads=1 update_threads=1 torch_threads=1 hydra.run.dir=DIR`` (in the old tree with
``PYTHONPATH=<old tree>``), then this on the two ``DIR/checkpoints/ckpt_2.pt``. Prints the number
of tensors compared (networks, optimisers, normaliser, samplers, RNG states), those that differ,
and whether the stored config text is the same; exits 1 if anything differs.
"""

from __future__ import annotations

import sys
from typing import Any

import torch

from exoplore.learn.checkpoint import read_checkpoint


def differences(a: Any, b: Any, path: str = "") -> tuple[int, list[str]]:
    """(tensors compared, paths that differ) of two nested checkpoint states."""
    if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor):
        same = a.dtype == b.dtype and a.shape == b.shape and torch.equal(a, b)
        return 1, [] if same else [path]
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return 0, [f"{path} keys {sorted(set(a) ^ set(b))}"]
        pairs = [(a[k], b[k], f"{path}/{k}") for k in a]
    elif isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and len(a) == len(b):
        pairs = [(x, y, f"{path}[{i}]") for i, (x, y) in enumerate(zip(a, b, strict=True))]
    else:
        return 0, [] if a == b else [path]
    n, bad = 0, []
    for x, y, p in pairs:
        m, d = differences(x, y, p)
        n, bad = n + m, bad + d
    return n, bad


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        raise SystemExit(__doc__)
    (a, step_a), (b, step_b) = (read_checkpoint(p) for p in argv)
    config_same = a.get("config") == b.get("config")
    n, bad = differences(
        {k: v for k, v in a.items() if k != "config"}, {k: v for k, v in b.items() if k != "config"}
    )
    print(
        f"iterations {step_a} and {step_b}: {n} tensors compared, {len(bad)} differ{': ' if bad else ''}"
        f"{', '.join(bad[:10])}; config text {'the same' if config_same else 'differs'}"
    )
    return 0 if not bad and config_same and step_a == step_b else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
