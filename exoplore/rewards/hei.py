"""Human-exoskeleton interaction terms: ``hei`` (paper), ``assist`` and ``none`` (ablations).

``k`` below is the unit gain ``kappa / 30 N m`` (docs/method.md sec. 6: K = 30 Nm * k; the authors'
HEI divides by the unit gain). Both terms switch off when ``kappa <= kappa_eps``,
where the exo applies no torque and the quotient is undefined: hei = 1 (multiplicative) or 0
(additive), as in the authors' code (docs/method.md sec. 7.8); assist = 0.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from exoplore.config import ConfigError
from exoplore.constants import KAPPA_PER_UNIT_GAIN  # the one 30 N m: K = 30 Nm * k
from exoplore.rewards import keys
from exoplore.rewards.base import REWARD_TERMS, RewardTerm, check_positive, read

EXP_CAP = 20.0  # largest exponent of the exponential assist form (e^20 ~ 5e8)


class _ExoPowerTerm(RewardTerm):
    """A per-side term of the exo power: ``form`` (one of ``FORMS``, the first by default) and
    ``z_scale`` set the shape; ``_per_side_input`` gives ``P_k / (z_scale k)``."""

    in_keys = (keys.EXO_POWER, keys.KAPPA)
    where = "reward.exo_power_term"
    FORMS: tuple[str, ...] = ()

    def __init__(
        self,
        form: str | None = None,
        z_scale: float = 5.0,
        kappa_eps: float = 1e-6,
    ) -> None:
        super().__init__()
        form = self.FORMS[0] if form is None else form
        if form not in self.FORMS:
            raise ConfigError(f"{self.where}.form={form!r} is not allowed; allowed: {', '.join(self.FORMS)}")
        check_positive(self.where, z_scale=z_scale, kappa_eps=kappa_eps)
        self.form, self.z_scale = form, float(z_scale)
        self.kappa_eps = float(kappa_eps)

    def _per_side_input(self, td: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """(``P_k / (z_scale k)`` [N, 2] with k clamped away from 0, mask [N] of sims with the exo on)."""
        kappa = read(td, keys.KAPPA)
        on = kappa > self.kappa_eps
        k = torch.clamp(kappa, min=self.kappa_eps) / KAPPA_PER_UNIT_GAIN
        return read(td, keys.EXO_POWER) / (self.z_scale * k.unsqueeze(-1)), on


@REWARD_TERMS.register("hei")
class HEIReward(_ExoPowerTerm):
    """Resistance minimisation, per side averaged over R, L (authors' type 0, bounded).

    ``form: multiplicative`` (default): ``mean_k exp(min(0, P_k) / (z_scale k))`` in (0, 1];
    ``form: additive``: ``mean_k max(0, 1 + min(0, P_k) / (z_scale k))`` in [0, 1]. When
    kappa ~ 0: 1 (multiplicative) or 0 (additive), as in the authors' code. The paper's
    ``1 + (1/kappa) sum min(0, P_k)`` is unbounded below, so falling early would pay; both
    forms here are bounded (docs/method.md sec. 7.8).
    """

    where = "reward.hei"
    FORMS = ("multiplicative", "additive")

    def forward(self, td: TensorDictBase) -> torch.Tensor:
        x, on = self._per_side_input(td)
        x = torch.clamp(x, max=0.0)
        per_side = torch.exp(x) if self.form == "multiplicative" else torch.clamp(1.0 + x, min=0.0)
        r = per_side.mean(dim=-1)
        off = 1.0 if self.form == "multiplicative" else 0.0
        return torch.where(on, r, torch.full_like(r, off))


@REWARD_TERMS.register("assist")
class AssistReward(_ExoPowerTerm):
    """Assist maximisation, per side averaged; 0 when kappa ~ 0.

    ``form: linear`` (default, the paper's ``(1 / Z) sum_s max(0, P_s)``):
    ``mean_k max(0, P_k) / (z_scale k)``; ``form: exponential`` (the authors' type 1):
    ``mean_k 0.5 exp(max(0, P_k) / (z_scale k))``, which grows without a useful bound: measured
    in a fine-tune from the walker (8 N m and up, ~10 W of assistive power), the term's batch mean
    was 6e5-3e6 against a gait term below 2, and the critic's explained variance stayed at 0.02
    (docs/method.md sec. 7.8).
    """

    where = "reward.assist"
    FORMS = ("linear", "exponential")

    def forward(self, td: TensorDictBase) -> torch.Tensor:
        x, on = self._per_side_input(td)
        x = torch.clamp(x, min=0.0)
        # the exponent is capped so that a power spike cannot overflow float32 into inf
        per_side = 0.5 * torch.exp(torch.clamp(x, max=EXP_CAP)) if self.form == "exponential" else x
        r = per_side.mean(dim=-1)
        return torch.where(on, r, torch.zeros_like(r))


@REWARD_TERMS.register("none")
class NoReward(RewardTerm):
    """Zero reward: the no-HEI ablation keeps the term slot (and its log column) at 0."""

    def forward(self, td: TensorDictBase) -> torch.Tensor:
        return torch.zeros(td.batch_size[:1], dtype=torch.float32, device=td.device)
