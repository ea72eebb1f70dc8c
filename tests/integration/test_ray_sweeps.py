"""Sweeps on Ray: ``hydra/launcher=ray`` composes with the object_store_memory workaround, the
launcher scripts pass the cluster's address, and a 2-job multirun completes on a local Ray
that the sweep starts itself (2 CPUs, no dashboard)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def launcher_config(*overrides: str):
    from hydra import compose, initialize_config_dir

    import exoplore.config  # noqa: F401  (the train schema)

    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose("train", ["hydra/launcher=ray", *overrides], return_hydra_config=True).hydra.launcher


def test_ray_launcher_composes_with_the_workaround():
    pytest.importorskip("hydra_plugins.hydra_ray_launcher")
    launcher = launcher_config("hydra.launcher.ray.init.address=auto")
    assert launcher._target_ == "hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher"
    # present and null: the plugin's setdefault leaves it, so joining a cluster is not refused
    assert "object_store_memory" in launcher.ray.init and launcher.ray.init.object_store_memory is None
    assert launcher.ray.init.address == "auto" and launcher.ray.remote.num_cpus == 1


def test_launcher_scripts_pass_the_ray_address():
    res = subprocess.run(
        [
            "bash",
            "launchers/mee_search.sh",
            "--cluster",
            "ray",
            "--cpus",
            "4",
            "--ray-address",
            "auto",
            "--dry-run",
        ],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    train = res.stdout.splitlines()[0].split()
    for arg in (
        "hydra/launcher=ray",
        "hydra.launcher.ray.remote.num_cpus=4",
        "hydra.launcher.ray.init.address=auto",
    ):
        assert arg in train
    assert "env.physics_threads=4" in train and "update_threads=4" in train


@pytest.mark.slow
def test_a_two_job_smoke_sweep_completes_on_a_local_ray(tmp_path):
    pytest.importorskip("ray")
    pytest.importorskip("hydra_plugins.hydra_ray_launcher")
    sweep = tmp_path / "sweep"
    cmd = [sys.executable, "train.py", "-m", "hydra/launcher=ray", "experiment=smoke", "seed=0,1"]
    cmd += ["logger=none", "env.physics_threads=1", "update_threads=1", f"hydra.sweep.dir={sweep}"]
    cmd += ["hydra.launcher.ray.init.num_cpus=2", "hydra.launcher.ray.init.include_dashboard=false"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    res = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    exports = sorted(p.parent.name.split("_")[0] for p in sweep.glob("*/generator.pt"))
    assert exports == ["0", "1"], list(sweep.iterdir())
