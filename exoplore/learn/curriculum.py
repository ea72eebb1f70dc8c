"""Training curriculum: reward-weight ramps and the widening of the gait-parameter distribution.

docs/method.md sec. 8 (impl): the arm and energy weights ramp over PPO iterations 2000-3000 (owned
by the reward composer, ``env.reward_composer.set_iteration``), and gait parameters start at
their mean and widen to uniform over the configured ranges over iterations 500-2000
(``env.gait_spread_iters``; ``env.set_gait_param_spread(frac)``, 0 = at the mean, 1 = uniform).
Both are pure functions of the iteration, so the curriculum state a checkpoint needs is the
iteration itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from exoplore.learn.env_parts import GaitSpreadable, RewardScheduled


@dataclass(frozen=True)
class GaitSpreadSchedule:
    """Spread fraction: 0 up to ``from_iter``, 1 from ``to_iter`` on, linear in between
    (``env.gait_spread_iters``, checked by :class:`exoplore.config.EnvConfig`)."""

    from_iter: int
    to_iter: int

    def __call__(self, iteration: int) -> float:
        if iteration >= self.to_iter:
            return 1.0
        if iteration <= self.from_iter:
            return 0.0
        return (iteration - self.from_iter) / (self.to_iter - self.from_iter)


class Curriculum:
    """Applies both schedules to an env for a PPO iteration; an env without one of the parts
    (:class:`~exoplore.learn.env_parts.RewardScheduled`,
    :class:`~exoplore.learn.env_parts.GaitSpreadable`) skips its schedule.

    ``apply(it)`` calls ``env.reward_composer.set_iteration(it)`` and
    ``env.set_gait_param_spread(spread(it))`` and returns loggable values: ``curriculum/spread``
    and ``curriculum/weight/<term>`` for every reward weight.
    """

    def __init__(self, env: Any, spread: GaitSpreadSchedule) -> None:
        self.env = env
        self.spread = spread
        self.composer = env.reward_composer if isinstance(env, RewardScheduled) else None
        self._set_spread = env.set_gait_param_spread if isinstance(env, GaitSpreadable) else None
        self.iteration: int | None = None

    def apply(self, iteration: int) -> dict[str, float]:
        self.iteration = int(iteration)
        out: dict[str, float] = {}
        if self.composer is not None:
            self.composer.set_iteration(self.iteration)
            out.update({f"curriculum/weight/{k}": float(w) for k, w in self.composer.weights.items()})
        if self._set_spread is not None:
            frac = self.spread(self.iteration)
            self._set_spread(frac)
            out["curriculum/spread"] = frac
        return out

    def state_dict(self) -> dict[str, Any]:
        return {
            "iteration": self.iteration,
            "from_iter": self.spread.from_iter,
            "to_iter": self.spread.to_iter,
        }
