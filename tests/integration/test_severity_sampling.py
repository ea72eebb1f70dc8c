"""Adaptive pathology-severity sampling wired into training: the sampler's documented formula,
the trainer feeding it the finished episodes' (severity, length), its bin metrics, and its state
in the trainer checkpoint (resume, and old checkpoints without it)."""

from __future__ import annotations

import pytest
import torch

from exoplore.config import train_config
from exoplore.learn.checkpoint import list_checkpoints, read_checkpoint
from exoplore.learn.trainer import Trainer
from exoplore.learn.training_env import make_training_env
from tests.envs_stub import make_stub_env
from tests.helpers import (
    BINS,
    EMA,
    SEVERITY_SMALL,
    expected_probabilities,
    make_sampler,
    make_severity_trainer,
)

torch.set_num_threads(1)


# ----------------------------------------------------------------------------- the sampler alone
def test_adaptive_sampler_moves_mass_to_bins_with_short_episodes():
    sampler = make_sampler()
    centres = (sampler.edges[:-1] + sampler.edges[1:]) / 2
    lengths = [200.0 - 20.0 * b for b in range(BINS)]  # low severity walks long, high falls early
    sampler.update(centres.repeat(3), torch.tensor(lengths).repeat(3))
    p = sampler.bin_probabilities()
    assert (p[1:] > p[:-1]).all() and p[4:].sum() > p[:4].sum()
    assert p.tolist() == pytest.approx(expected_probabilities(lengths), rel=1e-12)
    assert float(p.sum()) == pytest.approx(1.0)

    # A second batch: the EMA moves each bin it hits by ema of the gap (bin 7: 60 -> 64), others stay.
    sampler.update([centres[7], centres[7]], [90.0, 110.0])
    lengths[7] = 60.0 + EMA * (100.0 - 60.0)
    assert sampler.bin_length[7].item() == pytest.approx(64.0)
    assert sampler.bin_probabilities().tolist() == pytest.approx(expected_probabilities(lengths), rel=1e-12)

    # The draws follow the probabilities.
    draws = torch.bincount(sampler.bin_of(sampler.sample(40000)), minlength=BINS).double() / 40000
    torch.testing.assert_close(draws, sampler.bin_probabilities(), atol=0.01, rtol=0)


def test_bins_without_episodes_count_as_average():
    sampler = make_sampler()
    sampler.update([0.05, 0.95], [100.0, 20.0])  # only bins 0 and 7 seen; the 6 others count as 60
    p = sampler.bin_probabilities()
    assert p.tolist() == pytest.approx(expected_probabilities([100.0] + [60.0] * 6 + [20.0]), rel=1e-12)
    assert p[7] > p[3] > p[0]


def test_trainer_feeds_the_sampler_and_logs_its_bins(compose, tmp_path):
    trainer = make_severity_trainer(compose(SEVERITY_SMALL + ["iterations=3"]), tmp_path)
    sampler, env = trainer.severity_sampler, trainer.base_env
    assert sampler is env.sim.params.severity_sampler
    reference = make_sampler()  # fed by hand with the env's own record, batch by batch
    for _ in range(3):
        metrics = trainer.step()
        s, n = zip(*env.finished, strict=True)
        env.finished.clear()
        reference.update(torch.cat(s), torch.cat(n))
        assert metrics["train/episodes"] == torch.cat(n).numel() > 0
        torch.testing.assert_close(sampler.bin_length, reference.bin_length)
        assert torch.equal(sampler.bin_seen, reference.bin_seen)
    trainer.close()
    assert sampler.bin_seen.all()
    p = sampler.bin_probabilities()
    assert p[BINS // 2 :].sum() > p[: BINS // 2].sum() and p[-1] > p[0]  # short (severe) episodes win
    assert [metrics[f"pathology/bin_p/{b}"] for b in range(BINS)] == pytest.approx(p.tolist())
    assert [metrics[f"pathology/bin_len/{b}"] for b in range(BINS)] == pytest.approx(
        (sampler.bin_length / 50.0).tolist()
    )


def test_uniform_sampler_is_fed_but_not_logged_and_no_sampler_is_fine(compose, tmp_path):
    cfg = compose(SEVERITY_SMALL + ["iterations=1"])
    trainer = make_severity_trainer(cfg, tmp_path / "uniform", mode="uniform")
    metrics = trainer.step()
    trainer.close()
    assert trainer.severity_sampler.bin_seen.any()
    assert not any(k.startswith("pathology/") for k in metrics)
    trainer = Trainer(train_config(cfg), make_stub_env(cfg), tmp_path / "healthy", progress=False)
    assert trainer.severity_sampler is None
    metrics = trainer.step()
    assert not any(k.startswith("pathology/") for k in metrics)
    assert trainer.state_dict()["severity_sampler"] is None
    trainer.close()


def test_checkpoint_round_trips_the_sampler_state(compose, tmp_path):
    first = make_severity_trainer(compose(SEVERITY_SMALL + ["iterations=2"]), tmp_path)
    first.train()
    first.close()
    saved = first.severity_sampler.state_dict()
    assert saved["bin_seen"].any()
    path = list_checkpoints(tmp_path / "checkpoints")[-1][1]
    on_disk = read_checkpoint(path)[0]["severity_sampler"]
    assert torch.equal(on_disk["bin_length"], saved["bin_length"])
    assert torch.equal(on_disk["generator"], saved["generator"])

    # A resumed run (whose env starts with another seed) continues the statistics and the draws.
    resumed = make_severity_trainer(compose(SEVERITY_SMALL + ["iterations=3"]), tmp_path, seed=123)
    assert resumed.iteration == 2
    state = resumed.severity_sampler.state_dict()
    assert torch.equal(state["bin_length"], saved["bin_length"])
    assert torch.equal(state["bin_seen"], saved["bin_seen"])
    assert torch.equal(state["generator"], saved["generator"])
    assert torch.equal(resumed.severity_sampler.sample(16), first.severity_sampler.sample(16))
    resumed.close()

    # A checkpoint of a run without the sampler (switched on at this resume) loads; the sampler
    # keeps its own state.
    old = read_checkpoint(path)[0]
    old["severity_sampler"] = None
    fresh = make_severity_trainer(compose(SEVERITY_SMALL + ["iterations=3"]), tmp_path / "other", seed=5)
    before = fresh.severity_sampler.state_dict()
    fresh.load_state_dict(old)
    assert fresh.iteration == 2
    assert torch.equal(fresh.severity_sampler.bin_seen, before["bin_seen"])
    assert torch.equal(fresh.severity_sampler.generator.get_state(), before["generator"])
    fresh.close()


def test_one_iteration_on_the_real_gait_env_with_crouch(compose, tmp_path):
    """The real env's key contract: its sampler is found, fed the episodes' severities, checkpointed."""
    cfg = compose(
        ["experiment=smoke", "logger=none", "iterations=1", "env.physics_threads=1", "pathology=crouch"]
    )
    trainer = Trainer(train_config(cfg), make_training_env(cfg), tmp_path, progress=False)
    sampler = trainer.severity_sampler
    assert sampler is trainer.base_env.sim.params.severity_sampler and sampler.mode == "adaptive"
    assert not sampler.bin_seen.any()
    metrics = trainer.step()
    trainer.close()
    assert metrics["train/episodes"] > 0  # the untrained policy falls within about 1 s
    assert sampler.bin_seen.sum() >= 2  # per-episode severities, not a constant (0 would be bin 0 only)
    assert ((sampler.bin_length > 0) == sampler.bin_seen).all()
    assert sum(metrics[f"pathology/bin_p/{b}"] for b in range(sampler.bins)) == pytest.approx(1.0)
    saved = read_checkpoint(list_checkpoints(tmp_path / "checkpoints")[-1][1])[0]["severity_sampler"]
    assert torch.equal(saved["bin_length"], sampler.bin_length) and saved["range"] == (0.55, 1.0)
