"""Adaptive start-phase sampling (``env.phase0_sampler``): the real env draws each episode's
start phase from it and reports it in ``("info", "phase0")``; the trainer feeds it the finished
episodes' (start phase, length), logs its bins under ``phase0/`` and checkpoints it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from exoplore.config import ConfigError, Phase0SamplerConfig
from exoplore.learn.training_env import make_training_env
from tests.helpers import BINS, SEVERITY_SMALL, make_severity_trainer

torch.set_num_threads(1)


@pytest.mark.parametrize(
    "key, value",
    [("sampling", "sometimes"), ("bins", 0), ("temperature", 0.0), ("uniform_mix", 1.5), ("ema", 0.0)],
)
def test_bad_sampler_settings_name_the_key(key, value):
    with pytest.raises(ConfigError, match=f"env.phase0_sampler.{key}"):
        Phase0SamplerConfig(**{key: value})


def test_env_draws_start_phases_from_the_adaptive_sampler(compose):
    cfg = compose(
        [
            "env.num_envs=4",
            "env.phase0_sampler.sampling=adaptive",
            "env.phase0_sampler.bins=10",
            "env.phase0_sampler.uniform_mix=0.0",
            "env.phase0_sampler.temperature=0.05",
            "exo=none",
            "env.physics_threads=1",
        ]
    )
    env = make_training_env(cfg)
    sampler = env.sim.params.phase0_sampler
    assert sampler is not None and (sampler.low, sampler.high, sampler.bins) == (0.0, 1.0, 10)
    # episodes starting in [0.6, 0.7) end after 1 step, all others after 500: that bin takes
    # almost every draw (p = softmax(-(len/mean - 1)/T), T = 0.05)
    centres = np.arange(10) / 10 + 0.05
    sampler.update(torch.tensor(centres), torch.tensor([500.0] * 6 + [1.0] + [500.0] * 3))
    assert sampler.bin_probabilities()[6] > 0.99
    phases = np.concatenate([env.sim.params.sample(np.arange(4))["phase0"] for _ in range(50)])
    assert np.mean((phases >= 0.6) & (phases < 0.7)) > 0.97
    td = env.rollout(2, break_when_any_done=False)
    start = td["next", "info", "phase0"][:, 0].numpy()
    assert np.all((start >= 0.6) & (start < 0.7))
    np.testing.assert_allclose(start, env.sim.value["phase0"], rtol=1e-6)
    env.close()


def test_uniform_start_phase_has_no_sampler(compose):
    env = make_training_env(compose(["env.num_envs=2", "exo=none", "env.physics_threads=1"]))
    assert env.sim.params.phase0_sampler is None
    env.close()


def test_trainer_feeds_logs_and_checkpoints_the_start_phase_sampler(compose, tmp_path):
    stub = {"sampler_name": "phase0_sampler", "key": "phase0"}
    trainer = make_severity_trainer(compose(SEVERITY_SMALL + ["iterations=2"]), tmp_path, **stub)
    assert trainer.phase0_sampler is trainer.base_env.sim.params.phase0_sampler
    assert trainer.severity_sampler is None
    trainer.step()
    metrics = trainer.step()
    sampler = trainer.phase0_sampler
    assert sampler.bin_seen.all()
    p = sampler.bin_probabilities()
    assert p[-1] > p[0]  # the stand-in's late start phases end sooner
    assert [metrics[f"phase0/bin_p/{b}"] for b in range(BINS)] == pytest.approx(p.tolist())
    assert not any(k.startswith("pathology/") for k in metrics)
    state = trainer.state_dict()
    assert torch.equal(state["phase0_sampler"]["bin_length"], sampler.bin_length)
    trainer.close()
