"""What ``optimize.py`` and ``study.py`` share: the surrogate and optimiser keys and their checks.

Why typed: untyped, ``surrogate.epochs=abc`` composed fine and failed deep inside the fit. First in
each primary config's defaults list, the schema makes Hydra refuse an unknown key or a wrong
type at composition, naming the key; ranges of the fit settings are checked by
:class:`~exoplore.optimize.surrogate.FitConfig` (:func:`check_fit`), the others in
``__post_init__``, all before any work. Defaults are the paper's (as in conf/*.yaml).
Free-form nodes: ``surrogate_loss`` and ``optimizer`` (registered components with their own
keyword arguments, checked by building them).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from omegaconf import DictConfig, OmegaConf

from exoplore.config import ConfigError, check, check_seed, check_widths, typed_object
from exoplore.registry import build

if TYPE_CHECKING:
    from exoplore.optimize.surrogate import FitConfig


@dataclass
class SurrogateSchema:
    """The surrogate's architecture and fit settings (exoplore/optimize/surrogate.py)."""

    hidden: list[int] = field(default_factory=lambda: [256, 256])
    activations: list[str] = field(default_factory=lambda: ["gelu", "tanh"])  # one per hidden layer (impl)
    target: str = "cot"  # cot (paper) | log_cot: fit log CoT, so relative effects weigh alike at every gait
    epochs: int = 10_000  # paper: 1e4 full-batch epochs (GPU); on CPU use fewer or minibatches
    lr_init: float = 0.1
    lr_end: float = 5e-4
    schedule: str = "exponential"  # exponential: lr_init (lr_end / lr_init)^(t / T) | cosine
    batch_size: int | None = None  # None: full batch (paper)
    val_fraction: float = 0.1
    patience: int | None = 2000  # epochs without a better validation loss before stopping
    eval_every: int = 10
    lambda_grad: float = 5e-2  # in standardised units of inputs and CoT
    lambda_l1: float = 5e-4
    lambda_l2: float = 5e-4
    seed: int = 0  # conf/*.yaml: ${seed}
    device: str = "auto"  # auto: cuda when available

    def __post_init__(self) -> None:
        check_widths("surrogate.hidden", self.hidden)  # the rule of ppo.hidden and mcn.hidden


@dataclass
class CommonSchema:
    """Keys optimize.py and study.py share."""

    surrogate_loss: Any = None  # the surrogate_loss group (a registered loss)
    surrogate: SurrogateSchema = field(default_factory=SurrogateSchema)
    # slsqp | trust-constr | adam, with any keyword of exoplore.optimize.optimizers (impl: 256
    # starts for adam); conf/*.yaml add seed: ${seed}
    optimizer: Any = field(default_factory=lambda: {"name": "slsqp", "n_starts": 8})
    gait: str = "free"  # free: stride and cadence optimised too, under stride x cadence x 1.34 / 1.1 = v
    # The objective's CoT term is divided by the dataset's median CoT, so both lambdas are fractions
    # of a typical CoT: lambda_1 = 0.01 asks a full-range gain to save > 1% (objective.py docstring).
    lambda_1: float = 0.01  # |kappa| / (kappa box width, 21 N m) per speed
    lambda_2: float = 0.05  # speed-to-speed jumps of kappa and dt over their box widths
    seed: int = 0
    torch_threads: int = 1

    def __post_init__(self) -> None:
        check_seed("seed", self.seed)  # first: surrogate.seed and optimizer.seed default to ${seed}
        check_seed("surrogate.seed", self.surrogate.seed)
        if isinstance(self.optimizer, dict) and "seed" in self.optimizer:
            check_seed("optimizer.seed", self.optimizer["seed"])
        check(self.torch_threads >= 1, "torch_threads", self.torch_threads, "an integer >= 1")


def settings_of(cfg: DictConfig) -> dict:
    """The plain settings of a composed optimize.yaml / study.yaml, after the typed schema's
    range checks and :func:`~exoplore.config.check_finite`; a missing ``???`` value fails here."""
    typed_object(cfg)
    return OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)


def build_named(key: str, registry: Any, spec: Any) -> Any:
    """``build`` with an unknown name reported under its config key (``optimizer``, ``surrogate_loss``)."""
    try:
        return build(registry, spec)
    except KeyError as err:
        raise ConfigError(f"{key}: {err.args[0] if err.args else err}") from None


def check_gait(cfg: Mapping) -> None:
    """``gait`` is one of the objective's modes."""
    from exoplore.optimize.objective import GAIT_MODES

    if cfg["gait"] not in GAIT_MODES:
        raise ValueError(f"gait={cfg['gait']!r} is not allowed; allowed: {', '.join(GAIT_MODES)}")


def check_fit(cfg: Mapping) -> FitConfig:
    """The optimiser, then the surrogate's fit settings and loss, each built once to check it."""
    from exoplore.optimize.losses import SURROGATE_LOSSES
    from exoplore.optimize.optimizers import OPTIMIZERS
    from exoplore.optimize.surrogate import TARGETS, fit_config_from

    target = cfg["surrogate"].get("target", "cot")
    if target not in TARGETS:
        raise ValueError(f"surrogate.target={target!r} is not allowed; allowed: {', '.join(TARGETS)}")
    check_network(cfg["surrogate"])
    build_named("optimizer", OPTIMIZERS, cfg["optimizer"])
    fit_cfg = fit_config_from({**cfg["surrogate"], "loss": cfg["surrogate_loss"]})
    build_named("surrogate_loss", SURROGATE_LOSSES, fit_cfg.loss)
    return fit_cfg


def check_network(surrogate: Mapping) -> None:
    """One activation name per hidden layer, and a device this torch has (``auto`` takes CUDA
    only when there is one)."""
    import torch

    from exoplore.optimize.surrogate import ACTIVATIONS

    hidden, acts = list(surrogate["hidden"]), list(surrogate["activations"])
    check_widths("surrogate.hidden", hidden)
    check(
        len(acts) == len(hidden) and all(a in ACTIVATIONS for a in acts),
        "surrogate.activations",
        acts,
        f"one of {', '.join(sorted(ACTIVATIONS))} per hidden layer ({len(hidden)} in surrogate.hidden)",
    )
    device = str(surrogate.get("device", "auto"))
    try:
        dev = None if device == "auto" else torch.device(device)
    except (RuntimeError, ValueError):
        dev = torch.device("meta")  # not a device name: refused below
    n_cuda = torch.cuda.device_count()
    ok = dev is None or dev.type == "cpu" or (dev.type == "cuda" and (dev.index or 0) < n_cuda)
    cuda = f"cuda or cuda:N (N < {n_cuda})" if n_cuda else None
    allowed = ", ".join(x for x in ("'auto'", "cpu", cuda) if x)
    check(ok, "surrogate.device", device, allowed + ("" if cuda else " (this torch has no CUDA device)"))


def fit_cot_surrogate(data: Any, cfg: Mapping, fit_cfg: FitConfig) -> Any:
    """The MLP surrogate of ``data``'s CoT with the widths/activations of ``cfg["surrogate"]``
    (optimize and study fit the same way)."""
    from exoplore.optimize.surrogate import fit_surrogate

    return fit_surrogate(
        data.inputs(),
        data.cot,
        data.input_names,
        hidden=cfg["surrogate"]["hidden"],
        activations=cfg["surrogate"]["activations"],
        config=fit_cfg,
        target=cfg["surrogate"].get("target", "cot"),
    )


def dataset_cot_unit(path: str | Path) -> str | None:
    """The unit of a CoT dataset's CoT, which the surrogate's outputs keep: what sample.py wrote
    beside the dataset (``cot_unit`` of its sample_summary.json); None where it wrote none."""
    try:
        return json.loads((Path(path) / "sample_summary.json").read_text()).get("cot_unit")
    except (OSError, ValueError, AttributeError):
        return None
