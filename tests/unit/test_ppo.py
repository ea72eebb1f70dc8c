"""PoseNet and PPO parts against hand computations: fixed std, normaliser, GAE, KL term and rule,
explained variance, curriculum schedules, episode bookkeeping."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import ExplorationType

from exoplore.config import ConfigError, EnvConfig, PPOConfig
from exoplore.learn.curriculum import Curriculum, GaitSpreadSchedule
from exoplore.learn.episodes import EpisodeTracker
from exoplore.learn.posenet import OBS_CLIP, ObservationNormalizer, action_log_std, make_posenet
from exoplore.learn.ppo import KL_COEF_MIN, ClipKLPPOLoss, explained_variance, make_ppo
from tests.envs_stub import ACT_DIM, OBS_DIM, PointMassGaitEnv

torch.set_num_threads(1)


def small_cfg(**kw) -> PPOConfig:
    base = dict(hidden=[32, 32], frames_per_batch=128, minibatch_size=32, epochs=2, lr=1e-3)
    base.update(kw)
    return PPOConfig(**base)


def collect(env, actor, frames=128):
    torch.manual_seed(0)
    collector = Collector(
        env,
        actor,
        frames_per_batch=frames,
        total_frames=-1,
        exploration_type=ExplorationType.RANDOM,
        auto_register_policy_transforms=False,
    )
    batch = next(iter(collector))
    collector.shutdown(close_env=False)
    return batch


# ------------------------------------------------------------------------- PoseNet


def test_fixed_log_std_per_dim_and_not_learned():
    env = PointMassGaitEnv(num_envs=4)
    net = make_posenet(
        OBS_DIM, env.action_spec, small_cfg(log_std=1.0, log_std_upper_body=0.5), env.upper_body_action_mask
    )
    td = net.actor(TensorDict({"observation": torch.randn(5, OBS_DIM)}, [5]))
    assert torch.allclose(td["scale"], torch.tensor([math.e, math.e, math.exp(0.5)]).expand(5, 3))
    # every learnable parameter is in the mean MLP: the std has no gradient path
    learnable = {id(p) for p in net.actor.parameters()}
    assert learnable == {id(p) for p in net.head.mean_net.parameters()}
    # deterministic mode (rollouts) gives the mean, "action" = "loc"
    assert torch.equal(td["action"], td["loc"])
    with pytest.raises(ValueError, match="upper_body_mask has 2 entries; the action has 3 dims"):
        action_log_std(3, 1.0, 0.5, [True, False])


def test_initial_policy_mean_is_near_zero_residual():
    env = PointMassGaitEnv(num_envs=4)
    net = make_posenet(OBS_DIM, env.action_spec, small_cfg(), env.upper_body_action_mask)
    loc = net.head.loc(torch.randn(64, OBS_DIM) * 3)
    assert loc.abs().max() < 0.1


def test_normaliser_matches_numpy_over_all_batches_and_clips():
    norm = ObservationNormalizer(3)
    x = torch.randn(7, 3)
    assert torch.equal(norm(x), x.clamp(-OBS_CLIP, OBS_CLIP))  # identity before any statistics
    rng = np.random.default_rng(0)
    a = rng.normal([1.0, -2.0, 5.0], [0.5, 2.0, 0.1], size=(40, 3))
    b = rng.normal([1.5, -1.0, 5.0], [0.5, 2.0, 0.1], size=(4, 10, 3))  # leading dims flattened
    norm.update(torch.tensor(a, dtype=torch.float32))
    norm.update(torch.tensor(b, dtype=torch.float32))
    allx = np.concatenate([a, b.reshape(-1, 3)]).astype(np.float32).astype(np.float64)
    mean, std = allx.mean(0), allx.std(0)
    probe = np.array([[1.2, 0.0, 5.05], [100.0, -100.0, 4.0]])
    expected = np.clip((probe - mean) / std, -OBS_CLIP, OBS_CLIP)
    got = norm(torch.tensor(probe, dtype=torch.float32)).double().numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)
    assert norm.count == 80


# ------------------------------------------------------------------------- loss parts


def test_kl_term_is_the_closed_form_gaussian_kl_times_beta():
    env = PointMassGaitEnv(num_envs=4)
    net = make_posenet(OBS_DIM, env.action_spec, small_cfg(), env.upper_body_action_mask)
    loss = ClipKLPPOLoss(
        net.actor, net.critic, kl_coef=0.3, kl_target=0.01, entropy_bonus=False, loss_critic_type="l2"
    )
    obs = torch.randn(16, OBS_DIM)
    with torch.no_grad():
        td = net.actor(TensorDict({"observation": obs}, [16]))
        old_loc = td["loc"].clone()
        for p in net.head.mean_net.parameters():
            p.add_(0.05 * torch.randn_like(p))
        new_loc = net.head.loc(obs)
    td["advantage"] = torch.randn(16, 1)
    td["value_target"] = torch.randn(16, 1)
    out = loss(td)
    sigma = td["scale"]
    # KL(N(mu0, s) || N(mu1, s)) = sum_i (mu0 - mu1)^2 / (2 s^2), mean over the batch
    kl = ((old_loc - new_loc) ** 2 / (2 * sigma**2)).sum(-1).mean()
    assert torch.allclose(out["kl"], kl, rtol=1e-5)
    assert torch.allclose(out["loss_kl"], 0.3 * kl, rtol=1e-5)
    for key in ("loss_objective", "loss_critic", "clip_fraction"):
        assert key in out.keys()
    # the penalty has a gradient only through the new mean
    out["loss_kl"].backward()
    assert net.head.mean_net[0].weight.grad.abs().sum() > 0


@pytest.mark.parametrize("kl,factor", [(0.03, 1.5), (0.021, 1.5), (0.0049, 0.5), (0.01, 1.0), (0.019, 1.0)])
def test_adaptive_kl_rule(kl, factor):
    env = PointMassGaitEnv(num_envs=4)
    net = make_posenet(OBS_DIM, env.action_spec, small_cfg(), None)
    loss = ClipKLPPOLoss(net.actor, net.critic, kl_coef=0.01, kl_target=0.01, entropy_bonus=False)
    assert loss.adapt_kl_coef(kl) == pytest.approx(0.01 * factor)


def test_kl_coef_never_decays_to_zero():
    env = PointMassGaitEnv(num_envs=4)
    net = make_posenet(OBS_DIM, env.action_spec, small_cfg(), None)
    loss = ClipKLPPOLoss(net.actor, net.critic, kl_coef=0.01, kl_target=0.01, entropy_bonus=False)
    for _ in range(400):  # 0.01 * 0.5**400 underflows float32
        loss.adapt_kl_coef(0.0)
    assert float(loss.kl_coef) == pytest.approx(KL_COEF_MIN)
    assert loss.adapt_kl_coef(1.0) == pytest.approx(1.5 * KL_COEF_MIN)


def test_explained_variance_by_hand():
    target = torch.tensor([1.0, 2.0, 3.0, 4.0])
    value = torch.tensor([1.0, 2.5, 2.5, 4.0])
    # Var(target - value) = var([0, -0.5, 0.5, 0]) = 1/6; Var(target) = 5/3 (unbiased both)
    assert explained_variance(value, target) == pytest.approx(1 - (1 / 6) / (5 / 3))
    assert math.isnan(explained_variance(value, torch.ones(4)))


def gae_by_hand(reward, value, next_value, terminated, done, gamma, lmbda):
    """Per-sim backward recursion; bootstraps on truncation, not on termination."""
    n, t_len = reward.shape
    adv = np.zeros_like(reward)
    for i in range(n):
        running = 0.0
        for t in reversed(range(t_len)):
            if done[i, t]:
                running = 0.0
            delta = reward[i, t] + gamma * next_value[i, t] * (1 - terminated[i, t]) - value[i, t]
            running = delta + gamma * lmbda * running
            adv[i, t] = running
    return adv


def test_ppo_update_gae_metrics_and_parameters():
    env = PointMassGaitEnv(num_envs=4, horizon_s=0.2, drift_limit=0.8)  # short episodes: both end kinds
    cfg = small_cfg(gamma=0.9, lmbda=0.8)
    net = make_posenet(OBS_DIM, env.action_spec, cfg, env.upper_body_action_mask)
    ppo = make_ppo(net.actor, net.critic, cfg)
    batch = collect(env, net.actor)
    with torch.no_grad():

        def values(td):
            return net.critic(td.select("observation").clone())["state_value"].squeeze(-1).numpy()

        value, next_value = values(batch), values(batch["next"])
    nxt = batch["next"]
    assert nxt["terminated"].any() and nxt["truncated"].any()
    expected = gae_by_hand(
        nxt["reward"].squeeze(-1).numpy(),
        value,
        next_value,
        nxt["terminated"].squeeze(-1).float().numpy(),
        nxt["done"].squeeze(-1).numpy(),
        cfg.gamma,
        cfg.lmbda,
    )
    before = [p.detach().clone() for p in net.actor.parameters()]
    metrics = ppo.update(batch)
    np.testing.assert_allclose(batch["advantage"].squeeze(-1).numpy(), expected, rtol=1e-4, atol=1e-5)
    ev = explained_variance(torch.tensor(value).flatten(), batch["value_target"].flatten())
    assert metrics["explained_variance"] == pytest.approx(ev, rel=1e-5)
    assert metrics["num_minibatches"] == cfg.epochs * 128 / cfg.minibatch_size
    assert 0.0 <= metrics["clip_fraction"] <= 1.0 and metrics["kl"] >= 0
    # entropy of the fixed diagonal Gaussian: sum_i (0.5 log(2 pi e) + log sigma_i)
    log_std = action_log_std(ACT_DIM, cfg.log_std, cfg.log_std_upper_body, env.upper_body_action_mask)
    assert metrics["entropy"] == pytest.approx(float((0.5 * math.log(2 * math.pi * math.e) + log_std).sum()))
    assert any(not torch.equal(a, b) for a, b in zip(before, net.actor.parameters(), strict=True))
    assert ppo.num_updates == 1


def test_ppo_state_roundtrip_keeps_kl_coef_and_optimizer():
    env = PointMassGaitEnv(num_envs=4)
    cfg = small_cfg()
    net = make_posenet(OBS_DIM, env.action_spec, cfg, None)
    ppo = make_ppo(net.actor, net.critic, cfg)
    ppo.update(collect(env, net.actor))
    ppo.loss.kl_coef.fill_(0.123)
    state = ppo.state_dict()
    other = make_ppo(net.actor, net.critic, cfg)
    other.load_state_dict(state)
    assert float(other.loss.kl_coef) == pytest.approx(0.123) and other.num_updates == 1
    assert other.optimizer.state_dict()["state"][0]["step"] == ppo.optimizer.state_dict()["state"][0]["step"]


# ------------------------------------------------------------------------- curriculum


def test_gait_spread_schedule_values():
    s = GaitSpreadSchedule(*EnvConfig().gait_spread_iters)  # impl: 500 -> 2000
    assert [s(i) for i in (0, 500, 1250, 2000, 5000)] == [0.0, 0.0, 0.5, 1.0, 1.0]
    assert GaitSpreadSchedule(3, 3)(3) == 1.0
    with pytest.raises(ConfigError, match=r"env.gait_spread_iters=\[10, 5\] is not allowed"):
        EnvConfig(gait_spread_iters=[10, 5])


def test_curriculum_sets_reward_weights_and_spread_on_the_env():
    env = PointMassGaitEnv(num_envs=4)
    cur = Curriculum(env, GaitSpreadSchedule(0, 4))
    out = cur.apply(2)
    assert env.reward_composer.iteration == 2 and env.spread == 0.5
    assert out["curriculum/weight/effort"] == pytest.approx(0.05)  # ramp 0 -> 0.1 over 0-4
    assert out["curriculum/weight/track"] == 1.0 and out["curriculum/spread"] == 0.5
    # an env without the hooks is left alone
    assert Curriculum(object(), GaitSpreadSchedule(0, 4)).apply(3) == {}


# ------------------------------------------------------------------------- episodes


def test_episode_stats_from_torchrl_transforms_match_a_loop_across_batches():
    # the trainer's episode lengths and returns come from StepCounter/RewardSum through a real
    # collector, across batches (episodes span them); checked against the plain loop over the
    # batches' done and reward
    from torchrl.collectors import Collector

    from exoplore.learn.episodes import EPISODE_RETURN, EPISODE_STEPS, with_episode_stats
    from tests.envs_stub import PointMassGaitEnv

    env = with_episode_stats(PointMassGaitEnv(num_envs=3, horizon_s=0.3, drift_limit=0.05, seed=1))
    assert with_episode_stats(env) is env  # already carrying them
    policy = lambda td: td.set("action", torch.randn(*td.batch_size, 3))  # noqa: E731
    collector = Collector(env, policy, frames_per_batch=3 * 7, total_frames=3 * 7 * 4)
    tracker = EpisodeTracker(3)
    steps, ret, last = np.zeros(3, int), np.zeros(3), np.zeros(3, int)
    n_episodes = 0
    for batch in collector:
        done, reward = batch["next", "done"].squeeze(-1), batch["next", "reward"].squeeze(-1).double()
        exp_len, exp_ret = [], []
        for i in range(3):  # what the transforms and the tracker compute
            for t in range(7):
                steps[i] += 1
                ret[i] += float(reward[i, t])
                if done[i, t]:
                    exp_len.append(int(steps[i]))
                    exp_ret.append(ret[i])
                    last[i] = steps[i]
                    steps[i], ret[i] = 0, 0.0
        lengths, returns = tracker.update(
            done, batch["next", EPISODE_STEPS].squeeze(-1), batch["next", EPISODE_RETURN].squeeze(-1)
        )
        assert lengths.tolist() == exp_len
        np.testing.assert_allclose(returns.numpy(), exp_ret, rtol=1e-5, atol=1e-5)  # RewardSum: float32
        assert tracker.last_length.tolist() == last.tolist()
        assert tracker.typical_length() == pytest.approx(np.maximum(last, steps).mean())
        n_episodes += len(exp_len)
    collector.shutdown()
    assert tracker.steps.tolist() == steps.tolist()
    assert n_episodes >= 6  # episodes ended, some across batch boundaries (15-step horizon, 7-step batches)
