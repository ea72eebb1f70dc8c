"""Virtual root assistance on the real env: it holds the pelvis, evaluation envs never carry it, the
trainer logs, decays and checkpoints it (the force law and decay rules: tests/unit/test_root_assist.py)."""

from __future__ import annotations

import torch

from exoplore.sim.root_assist import NoAssist


def test_assist_holds_the_pelvis_in_the_env(compose):
    """A stiff lateral/vertical/orientation servo keeps the zero-residual body nearer its start pose."""
    from exoplore.learn.training_env import make_training_env

    def drift(assist: str) -> float:
        cfg = compose(
            [
                "experiment=smoke",
                "exo=none",
                "env.physics_threads=1",
                "env.actuation=torque",
                f"assist={assist}",
                "assist.episode_floor=1.0",
            ]
            if assist != "none"
            else ["experiment=smoke", "exo=none", "env.physics_threads=1", "env.actuation=torque"]
        )
        env = make_training_env(cfg, num_envs=2, seed=0)
        env.set_params(phase0=0.0, stride_ratio=1.0, cadence_ratio=1.0)
        td = env.reset()
        start = td["info", "pelvis_pos"].clone()
        for _ in range(40):
            td["action"] = torch.zeros(2, env.act_dim)
            td = env.step(td)["next"]
        env.close()
        return float((td["info", "pelvis_pos"][:, 1:] - start[:, 1:]).abs().max())

    assert drift("root_spring") < 0.5 * drift("none")


def test_evaluation_envs_never_carry_the_assist(compose):
    import functools

    from exoplore.config import MCNConfig
    from exoplore.learn.mcn import make_mcn
    from exoplore.rollout.runner import build_eval_env

    cfg = compose(["experiment=smoke", "env.physics_threads=1", "assist=root_spring"])

    class Gen:  # the evaluation env needs the generator's MCN (here a fresh one) and input size
        mcn = staticmethod(functools.partial(make_mcn, MCNConfig()))
        obs_dim = 409  # the smoke config's body without the exo

    env = build_eval_env(Gen(), cfg, batch=2, horizon_s=2.0, seed=0)
    assert isinstance(env.sim.assist, NoAssist)
    assert (env.reset()["info", "root_assist"] == 0).all()
    env.close()


def test_trainer_logs_decays_and_checkpoints_the_assist(compose, tmp_path):
    from exoplore.config import train_config
    from exoplore.learn.trainer import Trainer
    from exoplore.learn.training_env import make_training_env

    cfg = compose(
        [
            "experiment=smoke",
            "exo=none",
            "env.physics_threads=1",
            "assist=root_spring",
            "assist.length_frac=0.01",
            "assist.min_interval=1",
            "assist.decay=0.5",
            "logger=none",
        ]
    )
    env = make_training_env(cfg)
    trainer = Trainer(train_config(cfg), env, tmp_path, progress=False)
    m1 = trainer.step()
    m2 = trainer.step()
    assert m1["assist/level"] == 0.5 and m1["assist/decayed"] == 1.0 and m2["assist/level"] == 0.25
    trainer.save()
    trainer.close()
    resumed = Trainer(train_config(cfg), env, tmp_path, progress=False)
    assert resumed.root_assist.level == 0.25 and resumed.root_assist.last_decay == 2
    resumed.close()
