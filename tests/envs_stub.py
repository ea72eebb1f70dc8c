"""A cheap stand-in for the batched gait env: same TensorDict key contract, point-mass dynamics.

Each of the N simulations is a point mass that must track a target forward velocity ``v_des``
while a constant lateral drift pushes it sideways; it terminates when it drifts more than
``drift_limit`` metres off the line and is truncated after ``horizon_s`` seconds. Actions are
3-d and unbounded (the env scales them): forward command, lateral command and an "upper-body"
dim that only costs effort. Everything is deterministic except the target velocity at reset,
which is drawn from the env's own generator when the gait-parameter spread is above zero, so
a trainer run on it can be reproduced exactly.

Keys (batch ``[N]``, as the real env): "observation", "action", "reward" [N, 1], "done" /
"terminated" / "truncated" [N, 1], ("info", "forward_velocity" | "target_velocity") [N],
("reward_terms", name) [N], ("mcn", "A" | "b" | "tau_mcn"). The MCN tuples are a smooth
deterministic function of the state with an exact activation solution in [0, 1], so an MCN can
learn them. Attributes: ``upper_body_action_mask``, ``mcn``, ``muscle_groups``,
``reward_composer`` (the real :class:`RewardComposer` with plain-callable terms and a weight
ramp) and ``set_gait_param_spread``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from exoplore.learn.mcn import MuscleCoordinationNetwork, related_dofs_from_mask
from exoplore.rewards.compose import RewardComposer, WeightRamp

OBS_DIM, ACT_DIM = 4, 3
NUM_DOFS, NUM_MUSCLES = 2, 3
V_MEAN, V_HALF_RANGE = 1.0, 0.5


def _track(td: TensorDictBase) -> torch.Tensor:
    return torch.exp(-(((td["v"] - td["v_des"]) / 0.5) ** 2))


def _upright(td: TensorDictBase) -> torch.Tensor:
    return torch.exp(-((td["y"] / 0.5) ** 2))


def _effort(td: TensorDictBase) -> torch.Tensor:
    return -(td["arm"] ** 2)


class PointMassGaitEnv(EnvBase):
    batch_locked = True

    def __init__(
        self,
        num_envs: int = 4,
        control_hz: int = 50,
        horizon_s: float = 4.0,
        drift_limit: float = 1.0,
        action_scale: float = 1.0,
        mcn_hidden=(32, 32),
        seed: int = 0,
    ) -> None:
        super().__init__(batch_size=torch.Size([num_envs]))
        self.num_envs = num_envs
        self.control_hz = control_hz
        self.horizon_steps = max(1, round(horizon_s * control_hz))
        self.drift_limit = float(drift_limit)
        self.action_scale = float(action_scale)
        self.spread = 0.0
        self.rng = torch.Generator().manual_seed(seed)
        self.upper_body_action_mask = torch.tensor([False, False, True])
        spans = torch.tensor([[True, True, False], [False, True, True]])  # muscle 1 spans both DoFs
        with torch.random.fork_rng():  # a seeded MCN init that leaves the global RNG alone
            torch.manual_seed(seed)
            self.mcn = MuscleCoordinationNetwork(related_dofs_from_mask(spans), NUM_DOFS, hidden=mcn_hidden)
            # relu(tanh(.)) output: a muscle whose output starts negative on all inputs never gets a
            # gradient (with 3 muscles and near-constant inputs that happens for some seeds); start active.
            torch.nn.init.constant_(self.mcn.mlp[-1].bias, 0.3)
        self.muscle_groups = [[0, 1]]
        self.reward_composer = RewardComposer(
            {"track": _track, "upright": _upright, "effort": _effort},
            {"track": 1.0, "upright": 0.5, "effort": 0.1},
            curriculum={"effort": WeightRamp(start=0.0, end=0.1, from_iter=0, to_iter=4)},
        )
        n = self.batch_size
        self.observation_spec = Composite(
            observation=Unbounded((*n, OBS_DIM)),
            info=Composite(forward_velocity=Unbounded(n), target_velocity=Unbounded(n), shape=n),
            reward_terms=Composite({k: Unbounded(n) for k in ("track", "upright", "effort")}, shape=n),
            mcn=Composite(
                A=Unbounded((*n, NUM_DOFS, NUM_MUSCLES)),
                b=Unbounded((*n, NUM_DOFS)),
                tau_mcn=Unbounded((*n, NUM_DOFS)),
                shape=n,
            ),
            shape=n,
        )
        self.action_spec = Unbounded((*n, ACT_DIM))
        self.reward_spec = Unbounded((*n, 1))
        self.done_spec = Composite(
            {k: Categorical(2, (*n, 1), dtype=torch.bool) for k in ("done", "terminated", "truncated")},
            shape=n,
        )
        self.state = torch.zeros(num_envs, 4)  # v, y, v_des, step count

    def set_gait_param_spread(self, frac: float) -> None:
        if not 0.0 <= frac <= 1.0:
            raise ValueError(f"gait-parameter spread {frac} is not allowed; allowed: [0, 1]")
        self.spread = float(frac)

    def _set_seed(self, seed: int | None) -> None:
        self.rng = torch.Generator().manual_seed(0 if seed is None else int(seed))

    # --------------------------------------------------------------------------- helpers
    def _tuples(self, v: torch.Tensor, y: torch.Tensor) -> dict[str, torch.Tensor]:
        d = torch.arange(1, NUM_DOFS + 1).view(1, -1, 1)
        m = torch.arange(NUM_MUSCLES).view(1, 1, -1)
        A = 20.0 * (1.0 + 0.5 * torch.sin(v.view(-1, 1, 1) * d + m))
        b = 2.0 * torch.cos(y).unsqueeze(-1).expand(-1, NUM_DOFS)
        a_true = torch.sigmoid(torch.stack([v, y, v - y], -1))
        return {"A": A, "b": b, "tau_mcn": (A @ a_true.unsqueeze(-1)).squeeze(-1) + b}

    def _output(self, terms: dict[str, torch.Tensor] | None = None) -> TensorDict:
        v, y, v_des = self.state[:, 0], self.state[:, 1], self.state[:, 2]
        time_frac = self.state[:, 3] / self.horizon_steps  # lets the critic see the time left
        zeros = torch.zeros_like(v)
        terms = terms or {"track": zeros, "upright": zeros, "effort": zeros}
        return TensorDict(
            {
                "observation": torch.stack([v - v_des, v_des, y, time_frac], -1),
                "info": {"forward_velocity": v.clone(), "target_velocity": v_des.clone()},
                "reward_terms": terms,
                "mcn": self._tuples(v, y),
            },
            batch_size=self.batch_size,
        )

    # ------------------------------------------------------------------------------ EnvBase
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDict:
        mask = torch.ones(self.num_envs, dtype=torch.bool)
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(self.num_envs)
        v_des = torch.full((self.num_envs,), V_MEAN)
        if self.spread > 0:  # no draw at spread 0: a deterministic reset
            u = torch.rand(self.num_envs, generator=self.rng) * 2 - 1
            v_des = v_des + self.spread * V_HALF_RANGE * u
        fresh = torch.stack(
            [torch.zeros_like(v_des), torch.zeros_like(v_des), v_des, torch.zeros_like(v_des)], -1
        )
        self.state = torch.where(mask.unsqueeze(-1), fresh, self.state)
        out = self._output()
        out.update(
            {k: torch.zeros(self.num_envs, 1, dtype=torch.bool) for k in ("done", "terminated", "truncated")}
        )
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDict:
        action = tensordict["action"] * self.action_scale
        v, y, v_des, count = self.state.unbind(-1)
        # The env calls its MCN on the tuple of the current state (as the real env does per substep).
        with torch.no_grad():
            tup = self._tuples(v, y)
            self.last_activation = self.mcn(tup["A"], tup["tau_mcn"] - tup["b"])
        v = v + 0.5 * (action[:, 0] - v)
        y = y + 0.1 * (action[:, 1] + 0.3)
        count = count + 1
        self.state = torch.stack([v, y, v_des, count], -1)
        inputs = TensorDict({"v": v, "v_des": v_des, "y": y, "arm": action[:, 2]}, batch_size=self.batch_size)
        reward, values = self.reward_composer(inputs)
        terms = {k: values[k] for k in ("track", "upright", "effort")}
        terminated = (y.abs() > self.drift_limit) | ~torch.isfinite(v)
        truncated = (count >= self.horizon_steps) & ~terminated
        out = self._output(terms)
        out.update(
            {
                "reward": reward,
                "terminated": terminated.unsqueeze(-1),
                "truncated": truncated.unsqueeze(-1),
                "done": (terminated | truncated).unsqueeze(-1),
            }
        )
        return out


def make_stub_env(cfg, **overrides) -> PointMassGaitEnv:
    """``env_factory(cfg)`` for the trainer: sizes from ``cfg.env`` and ``cfg.mcn``."""
    kwargs = dict(
        num_envs=int(cfg.env.num_envs),
        control_hz=int(cfg.env.control_hz),
        horizon_s=float(cfg.env.horizon_s),
        mcn_hidden=tuple(cfg.mcn.hidden),
        seed=int(cfg.seed),
    )
    kwargs.update(overrides)
    return PointMassGaitEnv(**kwargs)
