"""Batched deterministic rollouts of an (untrained) exported generator on the real env."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from exoplore.config import train_config
from exoplore.envs import make_env
from exoplore.rollout.runner import RolloutOptions, normalize_samples, rollout
from tests.helpers import make_generator

torch.set_num_threads(1)
OPTS = RolloutOptions(skip_time=0.0, skip_cycles=0, n_cycles=2, max_duration_dev=None)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    from hydra import compose, initialize_config_dir

    from tests.helpers import CONF_DIR

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("train", ["experiment=smoke", "env.num_envs=2", "env.physics_threads=1"])
    return cfg, make_generator(cfg, tmp_path_factory.mktemp("gen") / "generator.pt")


SAMPLES = [
    dict(stride_ratio=1.0, cadence_ratio=1.0, kappa=5.0, delay=0.1),
    dict(stride_ratio=0.8, cadence_ratio=1.2, kappa=0.0, delay=0.0),
    dict(stride_ratio=1.2, cadence_ratio=0.9, kappa=12.0, delay=0.3),
]


@pytest.fixture(scope="module")
def result(setup):
    cfg, gen = setup
    # batch 2 over 3 samples: a full batch, then a short one
    return rollout(
        gen, cfg, SAMPLES, options=OPTS, duration_s=1.5, batch_size=2, record_qpos=[2], progress=False
    )


def test_shapes_params_and_falls(setup, result):
    cfg, _ = setup
    assert len(result.trajectories) == len(result.measures) == 3
    nq = result.model.nq
    for i, (traj, m, sample) in enumerate(zip(result.trajectories, result.measures, SAMPLES, strict=True)):
        t_len = traj.n_samples
        assert 2 <= t_len <= 76  # reset + at most 1.5 s x 50 Hz steps
        np.testing.assert_allclose(traj.time, np.arange(t_len) * 0.02, atol=1e-5)
        assert traj.joint_angles.shape == (t_len, 25) and len(traj.joint_names) == 25
        assert traj.activations.shape == (t_len, 80) and len(traj.muscle_names) == 80
        assert traj.grf.shape == (t_len, 3, 2)
        assert traj.exo_moment.shape == traj.exo_power.shape == (t_len, 2)
        assert traj.right_contact.shape == (t_len,)
        # the parameters the env reported at reset are the sample's
        for key in ("stride_ratio", "cadence_ratio", "kappa", "delay"):
            assert traj.meta["env_params"][key] == pytest.approx(sample[key], abs=1e-6), (i, key)
        assert traj.meta["sample_index"] == i
        # an untrained generator falls within the 1.5 s: reported, never a valid measure
        assert traj.fell and traj.meta["termination"] in ("fall", "unstable")
        assert traj.fall_time == pytest.approx(traj.time[-1]) and traj.fall_time < 1.5
        assert m.fell and not m.valid and m.status == "fell"
    # the recorded root height crosses the fall height exactly at the reported fall (sample 2)
    qpos = result.qpos[2]
    assert qpos.shape == (result.trajectories[2].n_samples, nq)
    assert result.trajectories[2].meta["termination"] == "fall"
    assert qpos[-1, 2] < cfg.env.fall_height <= qpos[:-1, 2].min() + 0.05


def test_matches_a_manual_env_loop(setup):
    """Recorded pelvis x / metabolic power equal a hand-written single-sim loop (rate moved back)."""
    cfg, gen = setup
    res = rollout(gen, cfg, [SAMPLES[0]], options=OPTS, duration_s=0.2, progress=False)
    traj = res.trajectories[0]
    env = make_env(train_config(cfg), mcn=gen.mcn, num_envs=1)
    env.set_params(stride_ratio=1.0, cadence_ratio=1.0, kappa=5.0, delay=0.1, phase0=0.0)
    td = env.reset()
    x, rate = [float(td["info", "pelvis_pos"][0, 0])], []
    for _ in range(10):
        td["action"] = gen.policy(td["observation"])
        td = env.step(td)["next"]
        x.append(float(td["info", "pelvis_pos"][0, 0]))
        rate.append(float(td["info", "mee_rate"][0]))
    env.close()
    assert traj.n_samples == 11 and not traj.fell
    np.testing.assert_allclose(traj.pelvis_x, x, rtol=1e-6)
    np.testing.assert_allclose(traj.metabolic_power[:10], rate, rtol=1e-6)  # [t_k, t_k+1) mean at t_k
    assert traj.metabolic_power[10] == pytest.approx(rate[-1])


def test_deterministic_and_batch_independent(setup, result):
    cfg, gen = setup
    again = rollout(
        gen, cfg, [SAMPLES[2], SAMPLES[0]], options=OPTS, duration_s=1.5, batch_size=2, progress=False
    )
    pairs = ((again.trajectories[0], result.trajectories[2]), (again.trajectories[1], result.trajectories[0]))
    for a, b in pairs:
        assert a.n_samples == b.n_samples
        # equal up to float32 rounding: the networks' matmul kernels may round differently for
        # another batch shape on some CPUs (seen: 3e-8 rad after 1.5 s)
        np.testing.assert_allclose(a.joint_angles, b.joint_angles, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(a.metabolic_power, b.metabolic_power, rtol=1e-5, atol=1e-6)


def test_durations_and_sample_checks():
    d = RolloutOptions().durations([1.0, 0.5])
    np.testing.assert_allclose(d, [3.0 + 17 * 1.1, 3.0 + 17 * 2.2])
    cols = normalize_samples([{"stride_ratio": 1.0, "cadence_ratio": 0.9}])
    assert cols["kappa"][0] == 0.0 and cols["delay"][0] == 0.0 and np.isnan(cols["severity"][0])
    np.testing.assert_array_equal(normalize_samples(np.array([[1.0, 1.1, 3.0]]))["kappa"], [3.0])
    with pytest.raises(ValueError, match="lacks 'cadence_ratio'"):
        normalize_samples([{"stride_ratio": 1.0}])
    with pytest.raises(ValueError, match="kappa=-1.0 is not allowed"):
        normalize_samples([{"stride_ratio": 1.0, "cadence_ratio": 1.0, "kappa": -1.0}])
    with pytest.raises(ValueError, match="unknown keys"):
        normalize_samples([{"stride_ratio": 1.0, "cadence_ratio": 1.0, "speed": 1.0}])
    with pytest.raises(ValueError, match="every sample or for none"):
        normalize_samples(
            [
                {"stride_ratio": 1.0, "cadence_ratio": 1.0, "severity": 0.5},
                {"stride_ratio": 1.0, "cadence_ratio": 1.0},
            ]
        )
