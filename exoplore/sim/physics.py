"""Batched physics behind one small interface; the CPU backend is ``mujoco.batch.Batch``.

The env and controllers talk to :class:`PhysicsBackend` only, so another backend (MuJoCo
Warp on a GPU) can replace :class:`BatchBackend` without touching them. Conventions:

- arrays are numpy, leading axis = simulation (N);
- after ``step`` / ``reset`` / ``forward`` the position- and velocity-dependent fields
  (``M``, ``qfrc_bias``, ``actuator_moment``/``_length``/``_velocity``, ``xpos``, ``xquat``)
  describe the *current* state, which is what stable PD and the muscle map need; fields of
  the acceleration stage (``cfrc_ext``, acceleration sensors in ``sensordata``) are those of
  the last step's dynamics, i.e. one substep behind (as MuJoCo's ``mj_step``);
- ``gainprm`` / ``biasprm`` (N, nu, 10) are per-simulation and writable (pathologies);
- a simulation whose state turns non-finite, that MuJoCo flags (bad qpos/qvel/qacc warning,
  after which MuJoCo resets it to ``qpos0``) or that raises, is marked in ``unstable`` until
  its next ``reset``; the others keep running.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import mujoco
import mujoco.batch
import numpy as np

_W = mujoco.mjtWarning
_INSTABILITY_WARNINGS = np.array(
    [int(w) for w in (_W.mjWARN_BADQPOS, _W.mjWARN_BADQVEL, _W.mjWARN_BADQACC, _W.mjWARN_BADCTRL)]
)
# derived fields bound by default: what stable PD, the muscle map, rewards and obs read
# (cfrc_ext is not among them: in MuJoCo 4 it includes the spatial tendons' pull on each body, so
# the feet's floor contact comes from contact sensors in sensordata; bind it explicitly if needed)
DEFAULT_FIELDS = (
    "M",
    "qfrc_bias",
    "qfrc_passive",
    "actuator_moment",
    "actuator_length",
    "actuator_velocity",
    "actuator_force",
    "xpos",
    "xquat",
    "cvel",
    "subtree_com",
    "sensordata",
)


def _ids(ids, nsim: int) -> np.ndarray:
    if ids is None:
        return np.arange(nsim)
    ids = np.asarray(ids)
    if ids.dtype == bool:
        if ids.shape != (nsim,):
            raise ValueError(f"a boolean ids mask must have shape ({nsim},), got {ids.shape}")
        return np.flatnonzero(ids)
    if ids.ndim != 1 or (ids.size and (ids.min() < 0 or ids.max() >= nsim)):
        raise ValueError(f"ids must be a 1-D array of simulation indices in [0, {nsim}), got {ids!r}")
    return np.unique(ids)


class PhysicsBackend(ABC):
    """N simulations of one MuJoCo model stepped together."""

    model: mujoco.MjModel
    nsim: int

    # --- state (live arrays; write qpos/qvel through reset) -------------------------------------
    @property
    @abstractmethod
    def qpos(self) -> np.ndarray: ...  # (N, nq)

    @property
    @abstractmethod
    def qvel(self) -> np.ndarray: ...  # (N, nv)

    @property
    @abstractmethod
    def ctrl(self) -> np.ndarray: ...  # (N, nu), writable

    @property
    @abstractmethod
    def time(self) -> np.ndarray: ...  # (N,)

    @property
    @abstractmethod
    def qfrc_applied(self) -> np.ndarray: ...  # (N, nv), writable; held until overwritten

    # --- derived fields at the current state ------------------------------------------------------
    @property
    def qfrc_bias(self) -> np.ndarray:  # (N, nv) Coriolis, centrifugal, gravity
        return self.field("qfrc_bias")

    @property
    def actuator_moment(self) -> np.ndarray:  # (N, nJmom) sparse, pattern moment_rowadr/colind
        return self.field("actuator_moment")

    @property
    def actuator_length(self) -> np.ndarray:  # (N, nu)
        return self.field("actuator_length")

    @property
    def actuator_velocity(self) -> np.ndarray:  # (N, nu)
        return self.field("actuator_velocity")

    @property
    def cfrc_ext(self) -> np.ndarray:  # (N, nbody, 6) contact + external wrench (rot, lin)
        return self.field("cfrc_ext")

    @property
    def xpos(self) -> np.ndarray:  # (N, nbody, 3)
        return self.field("xpos")

    @property
    def xquat(self) -> np.ndarray:  # (N, nbody, 4)
        return self.field("xquat")

    @abstractmethod
    def mass_matrix(self, out: np.ndarray | None = None) -> np.ndarray:
        """Dense joint-space inertia (N, nv, nv) at the current state. ``out``: an array this
        method returned before (reused without allocation; its structural zeros stay 0)."""

    def mass_matrix_csr(self) -> np.ndarray:
        """The inertia's lower triangle (N, nM) in ``MjData.M``'s CSR layout (``model.M_rownnz``,
        ``M_rowadr``, ``M_colind``), for sparse solvers; read-only."""
        m = self.model
        rows = np.repeat(np.arange(m.nv), m.M_rownnz)
        return self.mass_matrix()[:, rows, m.M_colind]

    def finite(self) -> np.ndarray:
        """(N,) bool: every qpos and qvel entry of the sim is finite."""
        return np.isfinite(self.qpos).all(axis=1) & np.isfinite(self.qvel).all(axis=1)

    def field(self, name: str) -> np.ndarray:
        """Any MjData field the backend was built to keep (its ``_fields``: name -> (N, ...)
        array), e.g. ``sensordata`` or ``qfrc_passive``; the derived properties above read it."""
        if name not in self._fields:
            raise KeyError(
                f"field {name!r} is not bound; pass it in {type(self).__name__}(fields=...); "
                f"bound: {', '.join(self._fields)}"
            )
        return self._fields[name]

    # --- per-sim model parameters ---------------------------------------------------------------
    @property
    @abstractmethod
    def gainprm(self) -> np.ndarray: ...  # (N, nu, 10), writable

    @property
    @abstractmethod
    def biasprm(self) -> np.ndarray: ...  # (N, nu, 10), writable

    # --- stepping -------------------------------------------------------------------------------
    @property
    @abstractmethod
    def unstable(self) -> np.ndarray: ...  # (N,) bool, sticky until reset

    @abstractmethod
    def step(self, ctrl: np.ndarray | None = None, nstep: int = 1) -> np.ndarray:
        """Set ``ctrl`` (N, nu) if given, advance every sim ``nstep`` physics steps; return the
        mask of sims that became unstable in this call."""

    @abstractmethod
    def reset(self, ids, qpos: np.ndarray, qvel: np.ndarray | None = None) -> None:
        """Restart sims ``ids`` (indices or a bool mask) at ``qpos`` (n, nq) / ``qvel`` (n, nv,
        default 0), controls zeroed, derived fields recomputed, ``unstable`` cleared."""

    @abstractmethod
    def forward(self, ids=None) -> None:
        """Recompute the derived fields of sims ``ids`` from their state."""


class BatchBackend(PhysicsBackend):
    """``mujoco.batch.Batch(model, nsim, nthread, persistent=True)`` (MuJoCo >= 4.0).

    ``fields``: derived MjData fields to bind (copied out after every call); bind what the
    hot path reads, since each costs a copy per step.
    """

    def __init__(
        self, model: mujoco.MjModel, nsim: int, nthread: int = 2, fields: tuple[str, ...] = DEFAULT_FIELDS
    ) -> None:
        if nsim < 1 or nthread < 1:
            raise ValueError(f"nsim={nsim}, nthread={nthread}: both must be >= 1")
        self.model, self.nsim = model, nsim
        self.batch = mujoco.batch.Batch(model, nsim, nthread, persistent=True)
        b = self.batch
        self._qpos, self._qvel, self._ctrl, self._time, self._applied = (
            b.bind(f) for f in ("qpos", "qvel", "ctrl", "time", "qfrc_applied")
        )
        self._fields = {name: b.bind(name) for name in dict.fromkeys((*fields, "M"))}
        self._gainprm = b.expand("actuator_gainprm")
        self._biasprm = b.expand("actuator_biasprm")
        # dense M from MuJoCo's CSR lower triangle: one fancy-index write per triangle
        nv = model.nv
        rows = np.repeat(np.arange(nv), model.M_rownnz)
        cols = model.M_colind.astype(int)
        self._m_lower = rows * nv + cols
        self._m_upper = cols * nv + rows
        self._posvel = self._state_slice(b.state, model.nq, model.nv)
        self._unstable = np.zeros(nsim, bool)
        self._warn_seen = np.zeros(nsim, dtype=np.int64)
        self._vel = int(mujoco.mjtStage.mjSTAGE_VEL)
        self.forward()

    def _state_slice(self, state: np.ndarray, nq: int, nv: int) -> np.ndarray | None:
        """qpos and qvel as one (N, nq + nv) view of the state rows when they sit side by side
        there (one finiteness test then covers both), else None."""
        item = state.itemsize
        start = (self._qpos.ctypes.data - state.ctypes.data) // item
        if not (
            0 <= start
            and start + nq + nv <= state.shape[1]
            and self._qvel.ctypes.data == self._qpos.ctypes.data + nq * item
            and self._qpos.strides[0] == self._qvel.strides[0] == state.strides[0]
        ):
            return None
        view = state[:, start : start + nq + nv]
        same = np.shares_memory(view, self._qpos) and np.shares_memory(view, self._qvel)
        return view if same else None

    # state
    @property
    def qpos(self) -> np.ndarray:
        return self._qpos

    @property
    def qvel(self) -> np.ndarray:
        return self._qvel

    @property
    def ctrl(self) -> np.ndarray:
        return self._ctrl

    @property
    def time(self) -> np.ndarray:
        return self._time

    @property
    def qfrc_applied(self) -> np.ndarray:
        return self._applied

    # derived
    def finite(self) -> np.ndarray:
        if self._posvel is None:
            return super().finite()
        return np.isfinite(self._posvel).all(axis=1)

    def mass_matrix(self, out: np.ndarray | None = None) -> np.ndarray:
        nv = self.model.nv
        if out is None:
            out = np.zeros((self.nsim, nv, nv))
        flat = out.reshape(self.nsim, nv * nv)
        m = self._fields["M"]
        flat[:, self._m_upper] = m
        flat[:, self._m_lower] = m
        return out

    def mass_matrix_csr(self) -> np.ndarray:
        return self._fields["M"]  # MuJoCo's own CSR array, copied out after every step

    # parameters
    @property
    def gainprm(self) -> np.ndarray:
        return self._gainprm

    @property
    def biasprm(self) -> np.ndarray:
        return self._biasprm

    # stepping
    @property
    def unstable(self) -> np.ndarray:
        return self._unstable

    def _warnings(self) -> np.ndarray:
        return self.batch.warning[:, _INSTABILITY_WARNINGS, 1].sum(axis=1)

    def _check(self, failed: np.ndarray | None = None) -> np.ndarray:
        warn = self._warnings()
        new = warn > self._warn_seen
        self._warn_seen = warn
        new |= ~self.finite()
        if failed is not None:
            new[failed] = True
        self._unstable |= new
        return new

    def step(self, ctrl: np.ndarray | None = None, nstep: int = 1) -> np.ndarray:
        if ctrl is not None:
            self._ctrl[:] = ctrl
        failed = None
        try:
            self.batch.step(nstep=nstep, stage=self._vel)
        except mujoco.batch.SimulationError as err:  # those sims kept their state; the rest ran
            failed = err.ids
        return self._check(failed)

    def reset(self, ids, qpos: np.ndarray, qvel: np.ndarray | None = None) -> None:
        ids = _ids(ids, self.nsim)
        if not ids.size:
            return
        qpos = np.broadcast_to(qpos, (len(ids), self.model.nq))
        if not np.isfinite(qpos).all():
            raise ValueError("reset qpos must be finite")
        self.batch.reset(ids, stage=int(mujoco.mjtStage.mjSTAGE_NONE))
        self._qpos[ids] = qpos
        self._qvel[ids] = 0.0 if qvel is None else qvel
        self._applied[ids] = 0.0
        self.forward(ids)
        self._unstable[ids] = False
        self._warn_seen[ids] = self._warnings()[ids]

    def forward(self, ids=None) -> None:
        self.batch.forward(None if ids is None else _ids(ids, self.nsim), stage=self._vel)


PHYSICS_BACKENDS = ("mujoco", "warp")


def make_backend(
    name: str,
    model: mujoco.MjModel,
    nsim: int,
    *,
    nthread: int = 2,
    device: str = "auto",
    fields: tuple[str, ...] = DEFAULT_FIELDS,
) -> PhysicsBackend:
    """The backend ``env.physics_backend`` names: ``mujoco`` (:class:`BatchBackend`, ``nthread``
    CPU threads) or ``warp`` (:class:`~exoplore.sim.physics_warp.WarpBackend` on ``device``)."""
    if name == "mujoco":
        if device not in ("auto", "cpu"):
            raise ValueError(f"env.physics_device={device!r} with the mujoco backend; allowed: auto, cpu")
        return BatchBackend(model, nsim, nthread, fields=fields)
    if name == "warp":
        try:  # the optional extra: imported only when asked for
            from exoplore.sim.physics_warp import WarpBackend
        except ImportError as err:
            raise ImportError(
                f"env.physics_backend=warp needs mujoco-warp ({err}); "
                "install it with pip install -e '.[warp]'"
            ) from err
        return WarpBackend(model, nsim, device=device, fields=fields)
    raise ValueError(f"env.physics_backend={name!r} is not allowed; allowed: {', '.join(PHYSICS_BACKENDS)}")
