"""Registered multi-start optimisers of a :class:`SpeedSweepObjective`.

* ``slsqp`` and ``trust-constr``: ``scipy.optimize.minimize`` on the flat ``(M*P,)`` vector with
  box bounds, the speed equality constraints (free gait) and the exact autograd gradient of the
  objective, in box-normalised coordinates; one run per start.
* ``adam``: all starts at once in one batched tensor, box handled by a sigmoid reparametrisation
  (and the speed constraint by eliminating the cadence), 256 starts (impl).

Starts (all feasible): one "decoupled grid start" (per speed, the best point of a coarse grid)
plus flat profiles from an LHS of the unit box (the same point at every speed).

The best start is the feasible one (speed residual < ``feasibility_tol``) with the lowest
objective. ``build(OPTIMIZERS, {"name": "slsqp", "n_starts": 8})(objective)`` runs one.
"""

from __future__ import annotations

import contextlib
import csv
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.optimize import BFGS, Bounds, NonlinearConstraint, minimize
from scipy.stats import qmc

from exoplore.optimize.objective import SpeedSweepObjective
from exoplore.registry import Registry

log = logging.getLogger(__name__)

OPTIMIZERS: Registry = Registry("optimiser")


@dataclass
class SpeedSweepResult:
    """Optimal gait and exo parameters per speed, plus what the multi-start saw."""

    speeds: np.ndarray
    stride_ratio: np.ndarray
    cadence_ratio: np.ndarray
    kappa: np.ndarray
    delay: np.ndarray
    cot: np.ndarray  # surrogate CoT at the optimum, per speed
    objective: float
    optimizer: str
    n_starts: int
    n_feasible: int
    start_objectives: np.ndarray  # final objective of every start (inf where infeasible)
    wall_s: float
    cot_unassisted: np.ndarray | None = None  # surrogate CoT at the same gait with kappa = delay = 0

    def table(self) -> dict[str, np.ndarray]:
        cols = {
            "speed": self.speeds,
            "stride_ratio": self.stride_ratio,
            "cadence_ratio": self.cadence_ratio,
            "kappa": self.kappa,
            "delay": self.delay,
            "cot": self.cot,
        }
        if self.cot_unassisted is not None:
            cols["cot_unassisted"] = self.cot_unassisted
            cols["reduction_pct"] = 100.0 * (1.0 - self.cot / self.cot_unassisted)
        return cols

    def to_csv(self, path: str | Path, cot_unit: str = "") -> Path:
        """:meth:`table` as CSV, with ``cot_unit`` naming the unit of its CoT columns (the dataset's;
        empty when unknown)."""
        path = Path(path)
        cols = self.table()
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow([*cols, "cot_unit"])
            w.writerows(
                [*row, cot_unit] for row in zip(*(np.round(v, 6) for v in cols.values()), strict=True)
            )
        return path


def single_threaded_blas():
    """Limit numpy's BLAS to one thread while scipy solves: the problems are small, and on a busy
    2-core machine OpenBLAS threads made SLSQP/trust-constr ~30x slower (measured). Needs the
    optional ``threadpoolctl``; without it (or with ``OPENBLAS_NUM_THREADS=1`` set) a no-op."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def total_variation(values: np.ndarray) -> float:
    """``sum_n |x_{n+1} - x_n|``: how much a parameter jumps from speed to speed."""
    return float(np.abs(np.diff(np.asarray(values))).sum())


def _check_starts(n_starts: int) -> int:
    if isinstance(n_starts, bool) or int(n_starts) != n_starts or n_starts < 1:
        raise ValueError(f"n_starts={n_starts!r} is not allowed; need an integer >= 1")
    return int(n_starts)


def _unit_starts(
    obj: SpeedSweepObjective, n_starts: int, seed: int, grid_start: bool = True, margin: float = 0.0
) -> np.ndarray:
    """``(n_starts, M, n_unit)`` starts in unit coordinates (see ``from_unit``).

    Start 0 (with ``grid_start``) is the per-speed best point of a coarse grid, i.e. the solution
    of the decoupled problem (lambda_2 = 0) to grid accuracy, so each speed starts in its own
    best basin. The others are LHS points copied to every speed (flat profiles: one basin for
    all speeds), which is where lambda_2 > 0 wants to end up.
    """
    n_flat = n_starts - 1 if grid_start else n_starts
    u = qmc.LatinHypercube(d=obj.n_unit, rng=np.random.default_rng(seed)).random(max(n_flat, 0))
    starts = np.repeat(u[:, None, :], obj.n_speeds, axis=1)
    if grid_start:
        starts = np.concatenate([decoupled_grid_start(obj)[None], starts])
    return margin + (1 - 2 * margin) * starts


def decoupled_grid_start(obj: SpeedSweepObjective, points: int = 11) -> np.ndarray:
    """``(M, n_unit)``: per speed, the grid point with the lowest CoT + lambda_1 |kappa| terms."""
    axes = [np.linspace(0, 1, points)] * (obj.n_unit - 2) + [
        np.linspace(0, 1, 2 * points - 1),
        np.linspace(0, 1, points),
    ]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, obj.n_unit)  # (G, n_unit)
    u = torch.as_tensor(np.repeat(grid[:, None, :], obj.n_speeds, axis=1))  # (G, M, n_unit)
    with torch.no_grad():
        per_speed = obj.per_speed(obj.from_unit(u))
    return grid[per_speed.argmin(0).numpy()]


def _finish(
    obj: SpeedSweepObjective, z_all: np.ndarray, name: str, start: float, feasibility_tol: float
) -> SpeedSweepResult:
    """Pick the best feasible start and package it."""
    z_t = torch.as_tensor(z_all, dtype=torch.float64)
    with torch.no_grad():
        values = obj.value(z_t).numpy()
        resid = obj.speed_residual(z_t).abs().amax(-1).numpy() if obj.gait == "free" else np.zeros(len(z_all))
    inside = np.all((z_all >= obj.lower - 1e-9) & (z_all <= obj.upper + 1e-9), axis=(1, 2))
    feasible = (resid < feasibility_tol) & inside & np.isfinite(values)
    scores = np.where(feasible, values, np.inf)
    if not feasible.any():
        log.warning(
            "%s: no start met the speed constraint within %g (best residual %.3g); "
            "returning the least infeasible",
            name,
            feasibility_tol,
            resid.min(),
        )
        best = int(np.argmin(resid))
    else:
        best = int(np.argmin(scores))
    z = z_all[best]
    parts = obj.split(torch.as_tensor(z))
    with torch.no_grad():
        cot = obj.cot(torch.as_tensor(z)).numpy()
    return SpeedSweepResult(
        obj.speeds.copy(),
        parts["stride_ratio"].numpy().copy(),
        parts["cadence_ratio"].numpy().copy(),
        z[:, -2].copy(),
        z[:, -1].copy(),
        cot,
        float(values[best]),
        name,
        len(z_all),
        int(feasible.sum()),
        scores,
        time.perf_counter() - start,
    )


class ScipyMultiStart:
    """Multi-start ``scipy.optimize.minimize`` (SLSQP or trust-constr) with autograd gradients."""

    def __init__(
        self,
        method: str,
        n_starts: int = 8,
        seed: int = 0,
        maxiter: int = 300,
        tol: float = 1e-9,
        feasibility_tol: float = 1e-5,
        grid_start: bool = True,
    ) -> None:
        self.method, self.n_starts, self.seed, self.grid_start = (
            method,
            _check_starts(n_starts),
            seed,
            grid_start,
        )
        self.maxiter, self.tol, self.feasibility_tol = int(maxiter), float(tol), float(feasibility_tol)

    def __call__(self, obj: SpeedSweepObjective) -> SpeedSweepResult:
        start = time.perf_counter()
        shape = obj.lower.shape
        # scipy works on x in [0, 1]^(M*P), z = lower + x * width: kappa (21 Nm) and delay (0.5 s)
        # then have comparable steps, which trust regions and SLSQP's line search need.
        lower, width = obj.lower.reshape(-1), (obj.upper - obj.lower).reshape(-1)

        def to_z(x: np.ndarray) -> np.ndarray:
            return (lower + x * width).reshape(shape)

        def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
            z = torch.tensor(to_z(x), dtype=torch.float64, requires_grad=True)
            value = obj.value(z)
            (grad,) = torch.autograd.grad(value, z)
            return float(value.detach()), grad.numpy().reshape(-1) * width

        def resid(x: np.ndarray) -> np.ndarray:
            return obj.speed_residual(torch.as_tensor(to_z(x))).numpy()

        def resid_jac(x: np.ndarray) -> np.ndarray:
            return obj.speed_residual_jacobian(to_z(x)) * width

        def resid_hess(x: np.ndarray, v: np.ndarray) -> np.ndarray:
            return obj.speed_residual_hessian(v) * np.outer(width, width)

        bounds = Bounds(np.zeros(lower.size), np.ones(lower.size))
        if obj.gait != "free":
            constraints = []
        elif self.method == "SLSQP":
            constraints = [{"type": "eq", "fun": resid, "jac": resid_jac}]
        else:
            constraints = [NonlinearConstraint(resid, 0.0, 0.0, jac=resid_jac, hess=resid_hess)]
        options = {"maxiter": self.maxiter}
        options.update({"ftol": self.tol} if self.method == "SLSQP" else {"gtol": self.tol, "xtol": self.tol})
        z0 = obj.from_unit(
            torch.as_tensor(_unit_starts(obj, self.n_starts, self.seed, self.grid_start))
        ).numpy()
        finals = []
        with single_threaded_blas():
            for z_start in z0:  # scipy is serial; the loop is over starts, not samples
                x0 = np.clip((z_start.reshape(-1) - lower) / width, 0.0, 1.0)
                res = minimize(
                    fun,
                    x0,
                    jac=True,
                    method=self.method,
                    bounds=bounds,
                    constraints=constraints,
                    hess=BFGS() if self.method == "trust-constr" else None,  # fresh per start
                    options=options,
                )
                finals.append(to_z(np.clip(res.x, 0.0, 1.0)))
        return _finish(obj, np.stack(finals), self.method.lower(), start, self.feasibility_tol)


@OPTIMIZERS.register("slsqp")
def slsqp(
    n_starts: int = 8, seed: int = 0, maxiter: int = 300, tol: float = 1e-9, grid_start: bool = True
) -> ScipyMultiStart:
    return ScipyMultiStart("SLSQP", n_starts, seed, maxiter, tol, grid_start=grid_start)


@OPTIMIZERS.register("trust-constr")
def trust_constr(
    n_starts: int = 2, seed: int = 0, maxiter: int = 300, tol: float = 1e-6, grid_start: bool = True
) -> ScipyMultiStart:
    """Slower than SLSQP per start (interior point + quasi-Newton), hence fewer default starts."""
    return ScipyMultiStart("trust-constr", n_starts, seed, maxiter, tol, grid_start=grid_start)


@OPTIMIZERS.register("adam")
class AdamMultiStart:
    """Batched Adam over ``n_starts`` starts; ``z = from_unit(sigmoid(theta))`` is always feasible."""

    def __init__(
        self,
        n_starts: int = 256,
        steps: int = 200,
        lr: float = 0.1,
        lr_end: float = 1e-3,
        seed: int = 0,
        grid_start: bool = True,
    ) -> None:
        self.n_starts, self.steps, self.seed, self.grid_start = (
            _check_starts(n_starts),
            int(steps),
            seed,
            grid_start,
        )
        if self.steps < 1 or not (0 < lr_end <= lr):
            raise ValueError(
                f"steps={steps!r}, lr={lr!r}, lr_end={lr_end!r} are not allowed; need steps >= 1 "
                "and 0 < lr_end <= lr"
            )
        self.lr, self.lr_end = float(lr), float(lr_end)

    def __call__(self, obj: SpeedSweepObjective) -> SpeedSweepResult:
        start = time.perf_counter()
        u0 = torch.as_tensor(_unit_starts(obj, self.n_starts, self.seed, self.grid_start, margin=0.02))
        theta = torch.logit(u0).requires_grad_(True)
        opt = torch.optim.Adam([theta], lr=self.lr)
        gamma = (self.lr_end / self.lr) ** (1.0 / max(self.steps - 1, 1))
        sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=gamma)
        for _ in range(self.steps):
            loss = obj.value(obj.from_unit(torch.sigmoid(theta))).sum()  # starts are independent
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
        with torch.no_grad():
            z = obj.from_unit(torch.sigmoid(theta)).numpy()
        return _finish(obj, z, "adam", start, feasibility_tol=1e-6)
