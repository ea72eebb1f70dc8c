"""MLP surrogate of cost of transport and its fit loop (paper "Exoskeleton Optimizer").

``Surrogate`` maps raw inputs (stride_ratio, cadence_ratio, kappa [Nm], delay [s] [, severity])
to CoT. The input/target standardisation (training-split mean and std) lives in buffers of the
module, so a saved surrogate is usable without its dataset and the network itself only ever
sees standardised values. Defaults follow the paper/impl: hidden [256, 256], GELU then Tanh,
Adam, lr 0.1 -> 5e-4, Huber(delta=1), lambda_grad 5e-2, lambda_L1 = lambda_L2 = 5e-4.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from exoplore.atomic import atomic_write
from exoplore.optimize.losses import SURROGATE_LOSSES, weight_penalties
from exoplore.registry import build

log = logging.getLogger(__name__)

ACTIVATIONS = {"gelu": nn.GELU, "tanh": nn.Tanh, "relu": nn.ReLU, "silu": nn.SiLU, "elu": nn.ELU}
# what the network is fitted to: the CoT itself (paper) or its logarithm, whose scale is the same
# for every gait, so a relative effect (the exo's -10%) weighs alike at slow and fast gaits
TARGETS = ("cot", "log_cot")
SCHEDULES = ("exponential", "cosine")
FORMAT = "exoplore-surrogate-v1"


def make_mlp(in_dim: int, hidden: Sequence[int], activations: Sequence[str] | str) -> nn.Sequential:
    """``Linear -> act`` per hidden layer, then ``Linear -> 1``; one activation name per layer."""
    hidden = list(hidden)
    acts = [activations] * len(hidden) if isinstance(activations, str) else list(activations)
    if not hidden or any(int(h) != h or h < 1 for h in hidden):
        raise ValueError(f"hidden={hidden!r} is not allowed; need a non-empty list of positive widths")
    if len(acts) != len(hidden) or any(a not in ACTIVATIONS for a in acts):
        raise ValueError(
            f"activations={acts!r} is not allowed; need one of {sorted(ACTIVATIONS)} per "
            f"hidden layer ({len(hidden)})"
        )
    layers: list[nn.Module] = []
    for width, act in zip(hidden, acts, strict=True):
        layers += [nn.Linear(in_dim, int(width)), ACTIVATIONS[act]()]
        in_dim = int(width)
    layers.append(nn.Linear(in_dim, 1))
    return nn.Sequential(*layers)


class Surrogate(nn.Module):
    """``cot = net((x - x_mean) / x_std) * y_std + y_mean`` for raw ``x`` of shape ``(..., d)``;
    with ``target="log_cot"`` that is the log of the CoT and ``forward`` returns its exp."""

    def __init__(
        self,
        input_names: Sequence[str],
        hidden: Sequence[int] = (256, 256),
        activations: Sequence[str] | str = ("gelu", "tanh"),
        target: str = "cot",
    ) -> None:
        super().__init__()
        if target not in TARGETS:
            raise ValueError(f"surrogate.target={target!r} is not allowed; allowed: {', '.join(TARGETS)}")
        self.target = target
        self.input_names = tuple(input_names)
        self.hidden = [int(h) for h in hidden]
        self.activations = (
            [activations] * len(self.hidden) if isinstance(activations, str) else list(activations)
        )
        self.net = make_mlp(len(self.input_names), self.hidden, self.activations)
        d = len(self.input_names)
        self.register_buffer("x_mean", torch.zeros(d))
        self.register_buffer("x_std", torch.ones(d))
        self.register_buffer("y_mean", torch.zeros(()))
        self.register_buffer("y_std", torch.ones(()))

    def set_standardisation(self, x: torch.Tensor, y: torch.Tensor) -> None:
        std = x.std(0)
        self.x_mean.copy_(x.mean(0))
        self.x_std.copy_(torch.where(std > 0, std, torch.ones_like(std)))  # a constant input stays as is
        self.y_mean.copy_(y.mean())
        self.y_std.copy_(y.std() if y.numel() > 1 and y.std() > 0 else torch.ones(()))

    def standardise(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.x_mean) / self.x_std

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.net(self.standardise(x)).squeeze(-1) * self.y_std + self.y_mean
        return y.exp() if self.target == "log_cot" else y

    def fit_target(self, cot: torch.Tensor) -> torch.Tensor:
        """What the network is fitted to (before standardisation) for a CoT."""
        return cot.log() if self.target == "log_cot" else cot

    def predict(self, x: np.ndarray) -> np.ndarray:
        """numpy in, numpy out, no autograd (figures, evaluation)."""
        with torch.no_grad():
            return self(torch.as_tensor(np.asarray(x), dtype=self.x_mean.dtype)).numpy()


@dataclass
class FitConfig:
    """Training settings. ``patience``: stop after that many epochs without a better val loss."""

    epochs: int = 10_000
    lr_init: float = 0.1
    lr_end: float = 5e-4
    schedule: str = "exponential"  # lr_t = lr_init (lr_end/lr_init)^(t/T); or "cosine" (annealing)
    batch_size: int | None = None  # None: full batch (paper)
    val_fraction: float = 0.1
    patience: int | None = 2000
    eval_every: int = 10
    lambda_grad: float = 5e-2
    lambda_l1: float = 5e-4
    lambda_l2: float = 5e-4
    loss: Any = "huber"  # a registered name, {"name": ..., **kwargs} or {"_target_": ...}
    seed: int = 0
    device: str = "cpu"  # "cpu", "cuda", or "auto" (cuda when available); the result is on the CPU

    def __post_init__(self) -> None:
        def need(ok: bool, key: str, allowed: str) -> None:
            if not ok:
                raise ValueError(f"surrogate.{key}={getattr(self, key)!r} is not allowed; allowed: {allowed}")

        need(int(self.epochs) == self.epochs and self.epochs >= 1, "epochs", "an integer >= 1")
        need(self.lr_init > 0, "lr_init", "> 0")
        need(0 < self.lr_end <= self.lr_init, "lr_end", f"in (0, lr_init={self.lr_init}]")
        need(self.schedule in SCHEDULES, "schedule", " or ".join(SCHEDULES))
        need(self.batch_size is None or self.batch_size >= 1, "batch_size", "null (full batch) or >= 1")
        need(0 <= self.val_fraction < 1, "val_fraction", "[0, 1)")
        need(self.patience is None or self.patience >= 1, "patience", "null or >= 1 epochs")
        need(self.eval_every >= 1, "eval_every", ">= 1")
        for key in ("lambda_grad", "lambda_l1", "lambda_l2"):
            need(getattr(self, key) >= 0, key, ">= 0")


@dataclass
class FitResult:
    model: Surrogate
    best_epoch: int
    epochs_run: int
    val_loss: float  # data loss on the validation split, standardised units (train loss if no split)
    val_rmse: float  # validation RMSE in CoT units
    wall_s: float
    history: dict[str, list[float]] = field(default_factory=dict)


def _scheduler(opt: torch.optim.Optimizer, cfg: FitConfig, steps: int):
    if cfg.schedule == "cosine":
        return torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(steps - 1, 1), eta_min=cfg.lr_end)
    gamma = (cfg.lr_end / cfg.lr_init) ** (1.0 / max(steps - 1, 1))
    return torch.optim.lr_scheduler.ExponentialLR(opt, gamma=gamma)


def surrogate_loss(
    model: Surrogate, data_loss: nn.Module, z: torch.Tensor, t: torch.Tensor, cfg: FitConfig
) -> tuple[torch.Tensor, torch.Tensor]:
    """(total loss, data loss) on standardised inputs ``z`` and targets ``t``."""
    if cfg.lambda_grad > 0:
        z = z.detach().requires_grad_(True)
    pred = model.net(z).squeeze(-1)
    data = data_loss(pred, t)
    total = data
    if cfg.lambda_grad > 0:
        (grad,) = torch.autograd.grad(pred.sum(), z, create_graph=True)  # same as gradient_penalty()
        total = total + cfg.lambda_grad * grad.pow(2).sum(-1).mean()  # without a second forward
    if cfg.lambda_l1 > 0 or cfg.lambda_l2 > 0:
        l1, l2 = weight_penalties(model.net)
        total = total + cfg.lambda_l1 * l1 + cfg.lambda_l2 * l2
    return total, data


def fit_surrogate(
    x: np.ndarray,
    y: np.ndarray,
    input_names: Sequence[str],
    *,
    hidden: Sequence[int] = (256, 256),
    activations: Sequence[str] | str = ("gelu", "tanh"),
    config: FitConfig | None = None,
    target: str = "cot",
) -> FitResult:
    """Fit a :class:`Surrogate` with Adam; keeps the weights of the best validation epoch.
    The losses are in standardised ``target`` units; ``val_rmse`` is in CoT units."""
    cfg = config or FitConfig()
    x = np.asarray(x, dtype=np.float32)
    y = np.asarray(y, dtype=np.float32).reshape(-1)
    if x.ndim != 2 or x.shape[1] != len(input_names) or len(x) != len(y):
        raise ValueError(f"x has shape {x.shape} and y {y.shape}; need (N, {len(input_names)}) and (N,)")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ValueError("x/y contain NaN or inf; load data with load_dataset(), which drops them")
    if target == "log_cot" and not (y > 0).all():
        raise ValueError(f"surrogate.target=log_cot needs every CoT > 0; the smallest is {y.min():.4g}")
    device = torch.device(
        "cuda"
        if cfg.device == "auto" and torch.cuda.is_available()
        else "cpu"
        if cfg.device == "auto"
        else cfg.device
    )
    gen = torch.Generator().manual_seed(cfg.seed)
    torch.manual_seed(cfg.seed)  # weight init
    perm = torch.randperm(len(x), generator=gen)
    n_val = int(round(cfg.val_fraction * len(x)))
    if n_val and len(x) - n_val < 2:
        raise ValueError(f"{len(x)} samples are too few for val_fraction={cfg.val_fraction}")
    val_idx, train_idx = perm[:n_val], perm[n_val:]
    xt, cot = torch.from_numpy(x), torch.from_numpy(y)
    model = Surrogate(input_names, hidden, activations, target)
    yt = model.fit_target(cot)
    model.set_standardisation(xt[train_idx], yt[train_idx])
    with torch.no_grad():
        z_all, t_all = model.standardise(xt), (yt - model.y_mean) / model.y_std
    model.to(device)
    z_all, t_all = z_all.to(device), t_all.to(device)
    z_tr, t_tr = z_all[train_idx.to(device)], t_all[train_idx.to(device)]
    z_va, t_va = (z_all[val_idx.to(device)], t_all[val_idx.to(device)]) if n_val else (z_tr, t_tr)
    data_loss = build(SURROGATE_LOSSES, cfg.loss)
    batch = len(z_tr) if cfg.batch_size is None else min(int(cfg.batch_size), len(z_tr))
    steps_per_epoch = math.ceil(len(z_tr) / batch)
    opt = torch.optim.Adam(model.net.parameters(), lr=cfg.lr_init)
    sched = _scheduler(opt, cfg, int(cfg.epochs) * steps_per_epoch)

    history: dict[str, list[float]] = {"epoch": [], "train_loss": [], "val_loss": [], "lr": []}
    best = (math.inf, 0, copy.deepcopy(model.net.state_dict()))
    start = time.perf_counter()
    epoch = 0
    for epoch in range(1, int(cfg.epochs) + 1):
        order = torch.randperm(len(z_tr), generator=gen).to(device) if steps_per_epoch > 1 else None
        for s in range(steps_per_epoch):
            rows = order[s * batch : (s + 1) * batch] if order is not None else slice(None)
            total, _ = surrogate_loss(model, data_loss, z_tr[rows], t_tr[rows], cfg)
            opt.zero_grad(set_to_none=True)
            total.backward()
            opt.step()
            sched.step()
        if epoch % cfg.eval_every == 0 or epoch == cfg.epochs:
            with torch.no_grad():
                val = float(data_loss(model.net(z_va).squeeze(-1), t_va))
            history["epoch"].append(epoch)
            history["train_loss"].append(float(total.detach()))
            history["val_loss"].append(val)
            history["lr"].append(opt.param_groups[0]["lr"])
            if not math.isfinite(val):
                log.warning(
                    "surrogate fit diverged at epoch %d (val loss %s); keeping epoch %d", epoch, val, best[1]
                )
                break
            if val < best[0]:
                best = (val, epoch, copy.deepcopy(model.net.state_dict()))
            elif cfg.patience is not None and epoch - best[1] >= cfg.patience:
                log.info("early stop at epoch %d: no val improvement since epoch %d", epoch, best[1])
                break
    model.net.load_state_dict(best[2])
    with torch.no_grad():
        if model.target == "cot":
            rmse = float(((model.net(z_va).squeeze(-1) - t_va) * model.y_std).pow(2).mean().sqrt())
        else:  # in CoT units, like the paper's target
            rows = val_idx if n_val else train_idx
            rmse = float((model(xt[rows].to(device)) - cot[rows].to(device)).pow(2).mean().sqrt())
    return FitResult(model.cpu(), best[1], epoch, best[0], rmse, time.perf_counter() - start, history)


def save_surrogate(model: Surrogate, path: str | Path, metadata: dict | None = None) -> Path:
    """Atomic save (temp file + ``os.replace``) of weights, standardisation and architecture."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": FORMAT,
        "input_names": list(model.input_names),
        "hidden": model.hidden,
        "activations": model.activations,
        "target": model.target,
        "state_dict": model.state_dict(),
        "metadata": dict(metadata or {}),
    }
    return atomic_write(path, lambda f: torch.save(payload, f))


def load_surrogate(path: str | Path) -> tuple[Surrogate, dict]:
    """Inverse of :func:`save_surrogate`: ``(model in eval mode, metadata)``."""
    payload = torch.load(Path(path), map_location="cpu", weights_only=True)
    if payload.get("format") != FORMAT:
        raise ValueError(
            f"{path} is not a saved surrogate (format {payload.get('format')!r}, expected {FORMAT!r})"
        )
    # surrogates saved before the log target existed fitted the CoT itself
    target = payload.get("target", "cot")
    model = Surrogate(payload["input_names"], payload["hidden"], payload["activations"], target)
    model.load_state_dict(payload["state_dict"])
    return model.eval(), payload["metadata"]


ARCHITECTURE_KEYS = ("hidden", "activations", "target")  # the Surrogate's, not FitConfig's


def fit_config_from(cfg: dict) -> FitConfig:
    """FitConfig from a config mapping, ignoring the architecture keys handled elsewhere."""
    names = set(asdict(FitConfig()))
    unknown = set(cfg) - names - set(ARCHITECTURE_KEYS)
    if unknown:
        raise ValueError(
            f"unknown surrogate settings {sorted(unknown)}; allowed: {sorted(names)} + "
            f"{', '.join(ARCHITECTURE_KEYS)}"
        )
    return FitConfig(**{k: v for k, v in cfg.items() if k in names})
