"""sample.py: LHS rollouts -> resumable CoT dataset (kill + resume, failure counts, bad input)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

import exoplore.apps.sample as app
from exoplore.apps.fitting import dataset_cot_unit
from exoplore.apps.generator import validate_eval
from exoplore.optimize.dataset import DatasetSpec, done_indices, load_dataset, read_status, shard_paths
from exoplore.optimize.lhs import DEFAULT_BOUNDS, latin_hypercube
from exoplore.optimize.speed import target_speed

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[2]
# 4 sims, 1 thread, short rollouts (the untrained generator falls within ~1 s anyway)
TINY = ["env.num_envs=4", "env.physics_threads=1", "rollout.duration_s=2.0", "progress=false"]


def compose_sample(overrides):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("sample", list(overrides))
    validate_eval(cfg)
    return cfg


def _cmd(generator_path, run_dir, *extra):
    return [
        sys.executable,
        str(ROOT / "sample.py"),
        f"generator={generator_path}",
        "n_samples=16",
        *TINY,
        f"hydra.run.dir={run_dir}",
        *extra,
    ]


def _env():
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def _check_exact(dataset_dir: Path, n: int, seed: int = 42) -> None:
    """Exactly ``n`` unique samples, each with the design's inputs of its index (independent LHS)."""
    assert done_indices(dataset_dir).tolist() == list(range(n))
    rows = {}
    for path in shard_paths(dataset_dir):
        with np.load(path) as shard:
            for j, i in enumerate(shard["index"]):
                assert int(i) not in rows, f"sample {i} written twice"
                rows[int(i)] = [shard[k][j] for k in DEFAULT_BOUNDS]
    design = latin_hypercube(DEFAULT_BOUNDS, n, seed)
    np.testing.assert_allclose(np.array([rows[i] for i in range(n)]), design, rtol=1e-12)
    data = load_dataset(dataset_dir)
    assert data.n_missing == 0 and data.n_duplicates == 0
    assert len(data) + data.n_nan_dropped == n


def test_sigkill_then_resume_gives_exactly_n_unique_samples(generator_path, tmp_path):
    """A real ``sample.py`` killed (SIGKILL) after its first shard, then resumed with dataset_dir."""
    dataset = tmp_path / "run1" / "dataset"
    proc = subprocess.Popen(
        _cmd(generator_path, tmp_path / "run1"),
        env=_env(),
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not list(dataset.glob("shard-*.npz")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    _, err = proc.communicate(timeout=30)
    n_before = done_indices(dataset).size
    assert 4 <= n_before < 16, (n_before, err[-2000:])  # killed mid-run, at least one whole shard
    run = subprocess.run(
        _cmd(generator_path, tmp_path / "run2", f"dataset_dir={dataset}"),
        env=_env(),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    _check_exact(dataset, 16)
    summary = json.loads((tmp_path / "run2" / "summary.json").read_text())
    assert summary["n_done"] == 16 and summary["n_simulated_this_run"] == 16 - n_before
    # the untrained generator falls every time: all 16 reported as failures, none silently lost
    assert summary["n_failed"] == 16 and summary["failures"] == {"fall": 16}
    assert summary["n_without_status"] == 0 and summary["samples_per_s"] > 0
    assert not list(dataset.glob(".*.tmp"))


class Interrupt(RuntimeError):
    pass


def test_interrupted_in_process_run_resumes_with_the_real_rollout(generator_path, tmp_path):
    cfg = compose_sample(
        [f"generator={generator_path}", "n_samples=10", *TINY, f"dataset_dir={tmp_path / 'ds'}"]
    )
    batches = []

    def stop_after_first(index):
        batches.append(index.tolist())
        raise Interrupt

    with pytest.raises(Interrupt):
        app.run_sampling(cfg, tmp_path / "a", on_batch=stop_after_first)
    assert batches == [[0, 1, 2, 3]] and done_indices(tmp_path / "ds").tolist() == [0, 1, 2, 3]
    summary = app.run_sampling(cfg, tmp_path / "b", on_batch=batches.append)
    assert [b.tolist() for b in batches[1:]] == [[4, 5, 6, 7], [8, 9]]  # a short last batch
    _check_exact(tmp_path / "ds", 10)
    assert summary["n_done"] == 10 and summary["n_simulated_this_run"] == 6
    again = app.run_sampling(cfg, tmp_path / "c", on_batch=batches.append)  # complete: nothing to do
    assert again["n_simulated_this_run"] == 0 and len(batches) == 3 and again["samples_per_s"] is None


def fake_rollout(generator, cfg, samples, options=None, env=None, progress=False):
    """Stand-in for the runner: CoT = 2 + stride + kappa/21 for kappa <= 14 Nm, higher gains fall,
    slow gaits (stride < 0.4) have too few cycles -- values a test can predict per sample."""
    s, c, k = (np.asarray(samples[key]) for key in ("stride_ratio", "cadence_ratio", "kappa"))
    measures, trajs = [], []
    for si, ci, ki in zip(s, c, k, strict=True):
        fell, few = ki > 14.0, si < 0.4 and ki <= 14.0
        valid = not (fell or few)
        status = "fell" if fell else "too_few_cycles" if few else "ok"
        measures.append(
            SimpleNamespace(
                cot_per_kg=2 + si + ki / 21 if valid else np.nan,
                valid=valid,
                fell=fell,
                status=status,
                speed=0.9 * target_speed(si, ci),
                n_cycles=10 if valid else 0,
                cot_cv=0.01 * si if valid else np.nan,
            )
        )
        trajs.append(SimpleNamespace(n_samples=50, meta={"termination": "unstable" if fell else "completed"}))
    return SimpleNamespace(measures=measures, trajectories=trajs)


def test_cot_rows_land_on_their_index_and_failures_are_counted_by_reason(generator_path, tmp_path):
    n = 40
    cfg = compose_sample(
        [
            f"generator={generator_path}",
            f"n_samples={n}",
            *TINY,
            "speed_column=measured",
            f"dataset_dir={tmp_path / 'ds'}",
            "env.num_envs=8",
        ]
    )
    summary = app.run_sampling(cfg, tmp_path / "run", rollout_fn=fake_rollout)
    x = latin_hypercube(DEFAULT_BOUNDS, n, 42)
    stride, cadence, kappa = x[:, 0], x[:, 1], x[:, 2]
    fell, few = kappa > 14, (stride < 0.4) & (kappa <= 14)
    ok = ~(fell | few)
    data = load_dataset(tmp_path / "ds")
    assert data.n_nan_dropped == int((~ok).sum()) and len(data) == int(ok.sum())
    np.testing.assert_array_equal(data.columns["index"], np.flatnonzero(ok))
    np.testing.assert_allclose(data.cot, 2 + stride[ok] + kappa[ok] / 21)
    np.testing.assert_allclose(data.speed, 0.9 * target_speed(stride[ok], cadence[ok]))
    assert summary["failures"] == {
        k: int(v) for k, v in (("unstable", fell.sum()), ("too_few_cycles", few.sum())) if v
    }
    assert summary["n_failed"] == int((~ok).sum()) and summary["n_valid"] == int(ok.sum())
    status = read_status(tmp_path / "ds")
    np.testing.assert_allclose(status["cot_cv"][ok], 0.01 * stride[ok])
    stored = json.loads((tmp_path / "ds" / "sample_summary.json").read_text())
    assert stored["n_done"] == n and stored["cot_unit"] == "alpha_beta units/kg/m"
    assert dataset_cot_unit(tmp_path / "ds") == stored["cot_unit"]  # what optimize.py and study.py report


def test_batches_group_similar_durations_and_rows_still_land_on_their_index(generator_path, tmp_path):
    n, batch = 40, 4  # one window of SORT_WINDOW_BATCHES = 8 batches holds 32 samples, then 8 more
    seen = []

    def recording(generator, cfg, samples, **kw):
        seen.append(np.asarray(samples["cadence_ratio"]))
        return fake_rollout(generator, cfg, samples, **kw)

    overrides = [o for o in TINY if not o.startswith("rollout.duration_s")]  # durations follow cadence
    cfg = compose_sample(
        [f"generator={generator_path}", f"n_samples={n}", *overrides, f"env.num_envs={batch}"]
    )
    cfg.dataset_dir = str(tmp_path / "ds")
    app.run_sampling(cfg, tmp_path / "run", rollout_fn=recording)
    cadence = latin_hypercube(DEFAULT_BOUNDS, n, 42)[:, 1]
    # by hand: the first 32 design rows sorted by cadence (slowest = longest first), 4 per batch
    first = np.sort(cadence[:32])
    np.testing.assert_allclose(np.concatenate(seen[:8]), first)
    np.testing.assert_allclose(np.concatenate(seen[8:]), np.sort(cadence[32:]))
    _check_exact(tmp_path / "ds", n)  # every row still carries its own design inputs


def test_batch_order_lowers_the_simulated_time():
    # durations 1, 3, 2, 4 s in batches of 2: in order {1, 3}, {2, 4} cost 2 x 3 + 2 x 4 = 14 sim-s;
    # sorted {4, 3}, {2, 1} cost 2 x 4 + 2 x 2 = 12
    order = app.batch_order(np.array([10, 11, 12, 13]), np.array([1.0, 3.0, 2.0, 4.0]), 2)
    assert order.tolist() == [13, 11, 12, 10]
    assert app.batch_order(np.array([], dtype=int), np.array([]), 2).size == 0


def test_a_status_file_without_its_shard_is_ignored(generator_path, tmp_path):
    cfg = compose_sample([f"generator={generator_path}", "n_samples=8", *TINY, f"dataset_dir={tmp_path}"])
    app.run_sampling(cfg, tmp_path / "run", rollout_fn=fake_rollout)
    # as if killed between the status file and the shard of a batch: its samples are not done
    (tmp_path / "shard-000000004-000000007.npz").unlink()
    assert read_status(tmp_path)["index"].tolist() == [0, 1, 2, 3]
    assert app.dataset_counts(tmp_path, 8)["n_missing"] == 4


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["bounds.kappa=[5,1]"], "inverted or empty range"),
        (["n_samples=0"], "n_samples=0 is not allowed"),
        (["method=sobol"], "method='sobol' is not allowed"),
        (["+bounds.foo=[0,1]"], "unknown ['foo']"),
        (["~bounds.delay"], "missing ['delay']"),
        (["bounds.kappa=[-1,5]"], "bounds.kappa=[-1.0, 5.0] is not allowed"),
    ],
)
def test_bad_settings_fail_before_any_rollout(generator_path, overrides, message):
    with pytest.raises(ValueError, match=r"is not allowed") as err:  # ConfigError, one line in the app
        compose_sample([f"generator={generator_path}", *overrides])
    assert message in str(err.value)


def test_design_errors_and_severity_axis(generator_path, tmp_path):
    cfg = compose_sample([f"generator={generator_path}", "n_samples=12", "method=grid", *TINY])
    with pytest.raises(ValueError, match="need k\\^4"):
        app.run_sampling(cfg, tmp_path / "grid", rollout_fn=fake_rollout)
    cfg = compose_sample([f"generator={generator_path}", "+bounds.severity=[0,0.3]", *TINY])
    with pytest.raises(ValueError, match="pathology is 'healthy'"):
        app.run_sampling(cfg, tmp_path / "sev", rollout_fn=fake_rollout)
    paper = {k: list(v) for k, v in DEFAULT_BOUNDS.items()}
    # a pathology generator samples severity over its training range, or inside the preset's range
    assert app.design_bounds(paper, {"name": "crouch", "severity": [0.6, 1.0]})["severity"] == [0.6, 1.0]
    assert app.design_bounds({**paper, "severity": [0.0, 0.2]}, "calcaneal")["severity"] == [0.0, 0.2]
    with pytest.raises(ValueError, match="outside its range"):
        app.design_bounds({**paper, "severity": [0.0, 0.6]}, "calcaneal")


def test_resume_refuses_another_design_or_generator(generator_path, tmp_path):
    base = [f"generator={generator_path}", "n_samples=8", *TINY, f"dataset_dir={tmp_path / 'ds'}"]
    app.run_sampling(compose_sample(base), tmp_path / "a", rollout_fn=fake_rollout)
    with pytest.raises(ValueError, match=r"differ in \{'seed': \(42, 1\)\}"):
        app.run_sampling(compose_sample([*base, "seed=1"]), tmp_path / "b", rollout_fn=fake_rollout)
    other = tmp_path / "other.pt"
    other.write_bytes(generator_path.read_bytes() + b"\0")  # a different file (sha256)
    cfg = compose_sample([*base[1:], f"generator={other}"])
    with pytest.raises(ValueError, match="another generator_sha256"):
        app.run_sampling(cfg, tmp_path / "c", rollout_fn=fake_rollout)
    assert DatasetSpec(8).to_json() == json.loads((tmp_path / "ds" / "manifest.json").read_text())
