"""Export of a trained gait data generator (PoseNet mean + MCN + observation normaliser).

One file, a plain ``torch.save`` of tensors and Python values (loadable with
``weights_only=True``), written atomically (temp file, fsync, ``os.replace``). It holds what
is needed to rebuild the networks without the trainer, config or env:

    format, posenet: {obs_dim, act_dim, hidden, log_std, mean_net (state dict)},
    normalizer: {mean, m2, count, clip, epsilon}, mcn: {related, num_dofs, hidden, input_scale,
    negative_slope, state_dict} or None, meta (free-form: iteration, config, ...)

The training config in ``meta`` is read as data: an export whose config names code (``_target_``,
a resolver interpolation) is refused before anything else is read (registry.read_stored_config).
An export with a non-finite weight (a diverged run, a damaged file) is refused on loading: its
policy would only ever output NaN, and a rollout would report a fall, not the cause.

:func:`load_generator` returns a :class:`Generator` whose ``policy(obs)`` is the deterministic
action (the Gaussian's mean) that rollouts use (docs/method.md sec. 12).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from exoplore.atomic import atomic_write
from exoplore.learn.mcn import MuscleCoordinationNetwork
from exoplore.learn.posenet import GaussianHead, ObservationNormalizer, make_mlp
from exoplore.registry import read_stored_config

FORMAT = "exoplore-generator/1"


def _find_head(actor: nn.Module) -> GaussianHead:
    if isinstance(actor, GaussianHead):
        return actor
    heads = [m for m in actor.modules() if isinstance(m, GaussianHead)]
    if len(heads) != 1:
        raise TypeError(
            f"expected a PoseNet actor (one GaussianHead inside), got {type(actor).__name__} "
            f"with {len(heads)}"
        )
    return heads[0]


def _linear_widths(net: nn.Module) -> list[int]:
    return [m.out_features for m in net.modules() if isinstance(m, nn.Linear)][:-1]


def _mcn_payload(mcn: MuscleCoordinationNetwork) -> dict[str, Any]:
    slopes = [m.negative_slope for m in mcn.mlp if isinstance(m, nn.LeakyReLU)]
    return {
        "related": mcn.related.cpu().clone(),
        "num_dofs": mcn.num_dofs,
        "hidden": _linear_widths(mcn.mlp),
        "input_scale": mcn.input_scale,
        "negative_slope": float(slopes[0]) if slopes else 0.2,
        "state_dict": {k: v.cpu() for k, v in mcn.state_dict().items()},
    }


def export_generator(
    path: str | os.PathLike,
    actor: nn.Module,
    mcn: MuscleCoordinationNetwork | None,
    normalizer: ObservationNormalizer,
    meta: Mapping[str, Any] | None = None,
) -> Path:
    """Write the generator to ``path`` atomically; returns the path.

    ``actor`` is the PoseNet ProbabilisticActor (or its :class:`GaussianHead`); ``normalizer`` the
    observation normaliser it uses; ``mcn`` may be None (an env without muscles). ``meta`` must
    hold plain values (numbers, strings, lists, dicts, tensors).
    """
    head = _find_head(actor)
    if not isinstance(normalizer, ObservationNormalizer):
        raise TypeError(f"normalizer must be an ObservationNormalizer, got {type(normalizer).__name__}")
    stats = normalizer.stats
    payload = {
        "format": FORMAT,
        "posenet": {
            "obs_dim": normalizer.obs_dim,
            "act_dim": int(head.log_std.numel()),
            "hidden": _linear_widths(head.mean_net),
            "log_std": head.log_std.cpu().clone(),
            "mean_net": {k: v.cpu() for k, v in head.mean_net.state_dict().items()},
        },
        "normalizer": {
            "mean": stats.mean.cpu().clone(),
            "m2": stats.m2.cpu().clone(),
            "count": stats.count.cpu().clone(),
            "clip": normalizer.clip,
            "epsilon": stats.epsilon,
        },
        "mcn": None if mcn is None else _mcn_payload(mcn),
        "meta": dict(meta or {}),
    }
    path = Path(path)
    atomic_write(path, lambda f: torch.save(payload, f))
    return path


class Generator(nn.Module):
    """A loaded gait data generator: ``policy(obs) -> action`` (deterministic), ``mcn``, ``meta``."""

    def __init__(
        self,
        head: GaussianHead,
        mcn: MuscleCoordinationNetwork | None,
        meta: dict[str, Any],
        source: str | None = None,
    ) -> None:
        super().__init__()
        self.head = head
        self.mcn = mcn
        self.meta = meta
        self.source = source  # the file it was loaded from (named in the apps' errors)
        self.eval()

    @property
    def obs_dim(self) -> int:
        return self.head.normalizer.obs_dim

    @property
    def act_dim(self) -> int:
        return int(self.head.log_std.numel())

    @torch.no_grad()
    def policy(self, obs: torch.Tensor) -> torch.Tensor:
        """Deterministic action (the policy mean) for observations ``(..., obs_dim)``."""
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(
                f"observation has {obs.shape[-1]} features; the generator expects {self.obs_dim}"
            )
        return self.head.loc(obs)

    def policy_module(self) -> TensorDictModule:
        """The deterministic policy as a TensorDictModule ("observation" -> "action") for env rollouts."""
        return TensorDictModule(_PolicyMean(self.head), in_keys=["observation"], out_keys=["action"])


class _PolicyMean(nn.Module):
    def __init__(self, head: GaussianHead) -> None:
        super().__init__()
        self.head = head

    @torch.no_grad()
    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head.loc(obs)


def load_generator(path: str | os.PathLike, map_location: Any = "cpu") -> Generator:
    """Rebuild the generator written by :func:`export_generator` (no trainer or config needed)."""
    path = Path(path)
    payload = _read_payload(path, map_location)
    meta = _checked_meta(payload, path)  # a ConfigError (a ValueError) that starts with the path
    try:
        generator = _rebuild(payload, meta)
    except (KeyError, TypeError, ValueError, RuntimeError) as err:  # a damaged or hand-made export
        raise ValueError(
            f"{path} is a damaged generator export ({type(err).__name__}: "
            f"{str(err).splitlines()[0] if str(err) else ''})"
        ) from err
    bad = [
        name for name, t in generator.state_dict().items() if t.is_floating_point() and not t.isfinite().all()
    ]
    if bad:
        more = f" and {len(bad) - 1} more" if len(bad) > 1 else ""
        raise ValueError(
            f"{path} holds non-finite weights (NaN or inf in {bad[0]}{more}); allowed: a generator "
            "whose every weight is finite (export one from an earlier checkpoint of that run)"
        )
    generator.source = str(path)
    return generator


def _read_payload(path: Path, map_location: Any) -> dict[str, Any]:
    """The export's dict; ValueError (one line) for a file that is not one: garbage, a checkpoint."""
    try:
        with warnings.catch_warnings():  # foreign bytes make torch warn before it fails; the error says it
            warnings.simplefilter("ignore", UserWarning)
            payload = torch.load(path, map_location=map_location, weights_only=True)
    except (OSError, MemoryError):
        raise
    except Exception as err:  # the unpickler fails in many ways on foreign bytes (KeyError: 101, ...)
        raise ValueError(
            f"{path} is not an exoplore generator export (torch.load cannot read it: {type(err).__name__})"
        ) from err
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise ValueError(
            f"{path} is not an exoplore generator export (format {found!r}; expected {FORMAT!r})"
        )
    return payload


def _checked_meta(payload: dict[str, Any], path: Path) -> dict[str, Any]:
    """The export's meta, its training config checked to name no code."""
    meta = payload.get("meta")
    if not isinstance(meta, Mapping):
        raise ValueError(f"{path} is a damaged generator export (meta is {type(meta).__name__})")
    meta = dict(meta)
    if meta.get("config"):
        meta["config"] = read_stored_config(meta["config"], str(path))
    return meta


def _rebuild(payload: dict[str, Any], meta: dict[str, Any]) -> Generator:
    pn, norm_state = payload["posenet"], payload["normalizer"]
    normalizer = ObservationNormalizer(pn["obs_dim"], epsilon=norm_state["epsilon"], clip=norm_state["clip"])
    normalizer.stats.mean.copy_(norm_state["mean"])
    normalizer.stats.m2.copy_(norm_state["m2"])
    normalizer.stats.count.copy_(norm_state["count"])
    mean_net = make_mlp(pn["obs_dim"], pn["act_dim"], pn["hidden"])
    mean_net.load_state_dict(pn["mean_net"])
    head = GaussianHead(normalizer, mean_net, pn["log_std"])
    mcn = None
    if payload["mcn"] is not None:
        m = payload["mcn"]
        mcn = MuscleCoordinationNetwork(
            m["related"],
            m["num_dofs"],
            hidden=m["hidden"],
            input_scale=m["input_scale"],
            negative_slope=m["negative_slope"],
        )
        mcn.load_state_dict(m["state_dict"])
    return Generator(head, mcn, meta)
