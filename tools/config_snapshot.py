"""Snapshot of every primary config under representative overrides, as JSON: before and after a
change to conf/ or to a schema, ``diff`` the two files to prove what the apps see is unchanged.

    python tools/config_snapshot.py > /tmp/before.json
    ... edit conf/ or exoplore/config.py ...
    python tools/config_snapshot.py > /tmp/after.json && diff /tmp/before.json /tmp/after.json

For each (app, overrides): the job config as YAML before resolution (keys, order, interpolation
text), the job config resolved, the typed object the app converts it to (its schema's
``OmegaConf.to_object``; train.py's through :func:`exoplore.config.validate`), and the Hydra
parts an app shows (``hydra.runtime.choices``, help, run/sweep dirs, job dir names). Runs no app.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CONF_DIR = ROOT / "conf"

GEN = "generator=models/healthy_noexo/generator.pt"
EVAL = [
    [],
    [GEN],
    [GEN, "groups_from_app=[mee]", "mee=umberger2010"],
    [GEN, "experiment=paper_noexo"],
    [GEN, "experiment=smoke"],
    [GEN, "pathology=crouch"],
    [GEN, "exo=none", "reward=none"],
    [GEN, "env.pd_damping=tracking", "ppo.lr=1e-4"],
]
CASES: dict[str, list[list[str]]] = {
    "train": [
        [],
        ["experiment=workstation"],
        ["experiment=smoke"],
        ["experiment=quick"],
        ["experiment=stand"],
        ["experiment=paper_exo"],
        ["experiment=paper_noexo"],
        ["exo=gems", "reward=hei"],
        ["exo=none", "reward=assist"],
        ["pathology=crouch"],
        ["mee=umberger2010"],
        ["logger=wandb"],
        ["logger=none"],
        ["collector=processes"],
        ["collector=ray"],
        ["assist=root_spring", "balance=simbicon"],
        ["env.pd_damping=tracking", "ppo.lr=1e-4", "mcn.epochs=2", "model.body_mass=60"],
        ["experiment=workstation", "assist=none", "exo=gems"],
    ],
    "rollout": [*EVAL, [GEN, "video.enabled=false"]],
    "pws": [*EVAL, [GEN, "grid.stride_ratio=null", "grid.stride_ratio=[0.8,1.0]"]],
    "sample": [*EVAL, [GEN, "bounds.kappa=[0,15]"]],
    "optimize": [
        [],
        ["dataset.path=synthetic"],
        ["dataset.path=synthetic", "surrogate_loss=mse", "optimizer.name=adam", "optimizer.n_starts=256"],
        ["dataset.path=synthetic", "speeds=null", "speeds=[0.8,1.0,1.2]", "+conditions.severity=0.2"],
        ["dataset.path=synthetic", "seed=3"],
    ],
    "study": [
        [],
        ["datasets={crouch: [a, b]}"],
        ["datasets={crouch: [a]}", "surrogate_loss=cauchy", "seed=2"],
    ],
    "report": [[], ["sweeps=outputs/x"], ["sweeps=[a,b]", "metrics=null"]],
}


def plain(obj: Any) -> Any:
    """A typed object (dataclasses, OmegaConf nodes) as JSON-able nested dicts and lists."""
    from omegaconf import DictConfig, ListConfig, OmegaConf

    if isinstance(obj, (DictConfig, ListConfig)):
        return OmegaConf.to_container(obj, resolve=True)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    return obj


def typed(app: str, job: Any) -> Any:
    from exoplore.apps.common import load_components
    from exoplore.config import typed_object, validate

    load_components()
    try:
        return plain(validate(job) if app == "train" else typed_object(job))
    except Exception as err:  # noqa: BLE001 - the snapshot records what the conversion says
        return f"{type(err).__name__}: {err}"


def snapshot(app: str, overrides: list[str]) -> dict[str, Any]:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf, open_dict

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(app, overrides, return_hydra_config=True)
    hydra = cfg.hydra
    hydra_part = {
        "choices": OmegaConf.to_container(hydra.runtime.choices),
        "help": OmegaConf.to_container(hydra.help),
        "run": OmegaConf.to_container(hydra.run),
        "sweep": OmegaConf.to_container(hydra.sweep),
        "job_config": OmegaConf.to_container(hydra.job.config),
    }
    with open_dict(cfg):
        del cfg["hydra"]
    return {
        "yaml": OmegaConf.to_yaml(cfg),
        "resolved": OmegaConf.to_container(cfg, resolve=True, throw_on_missing=False),
        "typed": typed(app, cfg),
        "hydra": hydra_part,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--apps", nargs="*", default=list(CASES), help="apps to snapshot (default: all)")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    for module in ("train", "rollout", "pws", "sample", "optimize", "study", "report"):
        __import__(f"exoplore.apps.{module}")  # each stores its schema in Hydra's ConfigStore
    out = {f"{app} {' '.join(ov)}".strip(): snapshot(app, ov) for app in args.apps for ov in CASES[app]}
    json.dump(out, sys.stdout, indent=1, default=str)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
