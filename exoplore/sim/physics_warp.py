"""MuJoCo Warp behind :class:`~exoplore.sim.physics.PhysicsBackend`: N worlds on a Warp device.

``WarpBackend`` keeps the interface's conventions (numpy arrays, leading axis = simulation,
position- and velocity-dependent fields current after every call, acceleration-stage fields one
substep behind) so the numpy control loop runs on it unchanged. One ``step`` is MuJoCo Warp's
``step2`` (actuation, acceleration, constraint solve, acceleration sensors, Euler) followed by
``step1`` (kinematics, tendons, collision, constraint assembly, position and velocity sensors)
at the new state: the same split ``mujoco.batch`` makes with ``stage=mjSTAGE_VEL``.

What differs from the C backend (``mujoco_warp`` 4.0; its documentation, "Differences from
MuJoCo"):

- Warp computes in float32; the numpy mirrors here are float64 copies of those values;
- MuJoCo Warp raises no warnings and never resets a world itself: a world is marked
  ``unstable`` when qpos, qvel or qacc leave MuJoCo's own bound (non-finite or above
  ``mjMAXVAL`` = 1e10, the test behind mjWARN_BADQPOS/QVEL/QACC) or when it overflows the
  contact or constraint buffers sized at construction (``nconmax``, ``njmax``);
- ``step1`` clears ``sensordata`` before the position sensors, so the acceleration-stage
  sensors (contact, touch, accelerometers) are saved around it and put back, as C MuJoCo keeps
  them.

Every call copies the state and the bound fields device -> host and the controls, applied
forces and per-world muscle parameters host -> device. On Warp's CPU device that is a cast
copy of a view; on a GPU it is a transfer per substep, which is why the GPU path meant for
throughput keeps the control step on the device too (docs/gpu.md). ``data`` and ``model``
(the Warp structures) and :meth:`torch_field` give that path the device arrays without copies.

Warp compiles its kernels on first use (about 90 s for this model on 2 CPU cores) and caches
them under ``WARP_CACHE_PATH`` (default: Warp's user cache directory).
"""

from __future__ import annotations

import re

import mujoco
import mujoco_warp as mjw
import numpy as np
import warp as wp

from exoplore.sim.physics import DEFAULT_FIELDS, PhysicsBackend, _ids

MAXVAL = 1e10  # mjMAXVAL: C MuJoCo's bound for a bad qpos/qvel/qacc
_OV = mjw.OverflowType
# buffer overflows that drop contacts or constraint rows: that world's dynamics are wrong
# (ITERATIONS / LS_ITERATIONS only say the solver stopped at its cap, as C MuJoCo may)
_FATAL_OVERFLOW = int(
    _OV.NEFC | _OV.NJMAX_NNZ | _OV.BROADPHASE | _OV.NARROWPHASE | _OV.CCD | _OV.CONTACT_MATCH
)
_DEVICE = re.compile(r"^(auto|cpu|cuda(:\d+)?)$")
ALWAYS = ("M", "qacc", "sensordata")  # mass_matrix, the instability test, the kept sensors
# Buffer sizes for the human: 4 foot boxes x 8 corners + 10 other collision geoms = 42 floor
# contacts at most, 4 rows each (pyramidal cone, condim 3), + 14 knee-coupling rows + 39 joint
# limits = 221 rows (quiet standing: 16 contacts, 78 rows). MuJoCo Warp's defaults (48, 64) overflow.
NCONMAX, NJMAX = 64, 256


@wp.kernel
def _restore_columns(saved: wp.array2d(dtype=float), cols: wp.array(dtype=int), out: wp.array2d(dtype=float)):
    world, k = wp.tid()
    c = cols[k]
    out[world, c] = saved[world, c]


def resolve_device(device: str) -> str:
    """``auto`` -> ``cuda:0`` where Warp sees a GPU, else ``cpu``; other values are checked."""
    if not isinstance(device, str) or not _DEVICE.match(device):
        raise ValueError(f"physics device {device!r} is not allowed; allowed: auto, cpu, cuda, cuda:<index>")
    wp.init()
    if device == "auto":
        return "cuda:0" if wp.get_cuda_device_count() > 0 else "cpu"
    if device.startswith("cuda") and wp.get_cuda_device_count() == 0:
        raise ValueError(f"physics device {device!r}: Warp sees no CUDA device here; allowed: cpu, auto")
    return device


class WarpBackend(PhysicsBackend):
    """``nsim`` worlds of ``model`` in MuJoCo Warp on ``device`` (``cpu``, ``cuda[:i]``, ``auto``).

    ``fields``: derived fields copied to the host after every call (as :class:`BatchBackend`'s
    ``fields``). ``nconmax`` / ``njmax``: contacts and constraint rows per world (a world
    that overflows them is marked unstable). ``graph``: on a GPU, capture one step in a CUDA
    graph and replay it.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        nsim: int,
        device: str = "auto",
        fields: tuple[str, ...] = DEFAULT_FIELDS,
        nconmax: int = NCONMAX,
        njmax: int = NJMAX,
        graph: bool = False,
    ) -> None:
        if nsim < 1:
            raise ValueError(f"nsim={nsim}: must be >= 1")
        self.model, self.nsim = model, nsim
        self.device = resolve_device(device)
        names = tuple(dict.fromkeys((*fields, *ALWAYS)))
        with wp.ScopedDevice(self.device):
            # per-world muscle parameters (pathologies write them per simulation)
            batched = {"actuator_gainprm": nsim, "actuator_biasprm": nsim}
            self.wmodel = mjw.put_model(model, batch_sizes=batched)
            self.wdata = mjw.make_data(model, nworld=nsim, nconmax=nconmax, njmax=njmax)
        d = self.wdata
        unknown = [
            n for n in names if not isinstance(getattr(d, n, None), wp.array) or _rows(getattr(d, n)) != nsim
        ]
        if unknown:
            raise KeyError(f"field {unknown[0]!r} is not a per-world MuJoCo Warp Data array; fields: {names}")
        self._dev = {n: getattr(d, n) for n in names}
        self._fields = {n: np.zeros(_host_shape(a)) for n, a in self._dev.items()}
        self._qpos, self._qvel = np.zeros((nsim, model.nq)), np.zeros((nsim, model.nv))
        self._ctrl, self._time = np.zeros((nsim, model.nu)), np.zeros(nsim)
        self._applied = np.zeros((nsim, model.nv))
        self._gainprm = np.repeat(model.actuator_gainprm[None], nsim, axis=0)
        self._biasprm = np.repeat(model.actuator_biasprm[None], nsim, axis=0)
        self._sent_gain, self._sent_bias = self._gainprm.copy(), self._biasprm.copy()
        nv = model.nv
        rows = np.repeat(np.arange(nv), model.M_rownnz)
        cols = model.M_colind.astype(int)
        self._m_lower, self._m_upper = rows * nv + cols, cols * nv + rows
        # acceleration-stage sensor columns, kept across step1's sensordata clear
        acc = np.flatnonzero(model.sensor_needstage == int(mujoco.mjtStage.mjSTAGE_ACC))
        cols = [np.arange(model.sensor_adr[s], model.sensor_adr[s] + model.sensor_dim[s]) for s in acc]
        self._acc_cols = np.concatenate(cols).astype(np.int32) if cols else np.zeros(0, np.int32)
        with wp.ScopedDevice(self.device):
            self._acc_cols_dev = wp.array(self._acc_cols, dtype=int)
            self._saved = wp.zeros_like(d.sensordata)
        self._unstable = np.zeros(nsim, bool)
        self._overflow_seen = np.zeros(nsim, np.int64)
        self._graph = None
        self.use_graph = graph  # may be switched after construction (benchmarks/gpu_backend.py)
        self.forward()

    # --- warp side ------------------------------------------------------------------------------
    @property
    def data(self) -> mjw.Data:
        return self.wdata

    def torch_field(self, name: str):
        """A Data array as a torch tensor on the device, sharing memory (``wp.to_torch``)."""
        return wp.to_torch(getattr(self.wdata, name))

    def _keep_acc_sensors(self, run) -> None:
        """Run ``run`` (which calls ``step1``) with the acceleration-stage sensors kept."""
        d = self.wdata
        if self._acc_cols.size:
            wp.copy(self._saved, d.sensordata)
        run()
        if self._acc_cols.size:
            wp.launch(
                _restore_columns,
                dim=(self.nsim, self._acc_cols.size),
                inputs=[self._saved, self._acc_cols_dev],
                outputs=[d.sensordata],
            )

    def _advance(self) -> None:
        m, d = self.wmodel, self.wdata
        mjw.step2(m, d)
        self._keep_acc_sensors(lambda: mjw.step1(m, d))

    def _advance_once(self) -> None:
        if self.use_graph and not self.device.startswith("cuda"):
            raise ValueError(f"use_graph=True needs a CUDA device; physics device is {self.device!r}")
        if not self.use_graph:
            self._advance()
            return
        if self._graph is None:  # the first call compiles and runs; its capture replays after
            self._advance()
            with wp.ScopedCapture(device=self.device) as capture:
                self._advance()
            self._graph = capture.graph
            return
        wp.capture_launch(self._graph)

    def _upload(self) -> None:
        d, m = self.wdata, self.wmodel
        d.ctrl.assign(self._ctrl.astype(np.float32))
        d.qfrc_applied.assign(self._applied.astype(np.float32))
        # muscle parameters change at resets only: one comparison per call, a copy when changed
        if not np.array_equal(self._gainprm, self._sent_gain):
            m.actuator_gainprm.assign(self._gainprm.astype(np.float32))
            self._sent_gain[:] = self._gainprm
        if not np.array_equal(self._biasprm, self._sent_bias):
            m.actuator_biasprm.assign(self._biasprm.astype(np.float32))
            self._sent_bias[:] = self._biasprm

    def _download(self) -> None:
        d = self.wdata
        np.copyto(self._qpos, d.qpos.numpy())
        np.copyto(self._qvel, d.qvel.numpy())
        np.copyto(self._time, d.time.numpy())
        for name, arr in self._dev.items():
            np.copyto(self._fields[name], arr.numpy().reshape(self._fields[name].shape))

    def _check(self) -> np.ndarray:
        qacc = self._fields["qacc"]
        bad = np.zeros(self.nsim, bool)
        for arr in (self._qpos, self._qvel, qacc):
            with np.errstate(invalid="ignore"):
                bad |= ~(np.abs(arr) <= MAXVAL).all(axis=1)  # NaN fails the comparison too
        overflow = self.wdata.overflow.numpy().astype(np.int64) & _FATAL_OVERFLOW
        bad |= (overflow & ~self._overflow_seen) != 0
        self._overflow_seen |= overflow
        new = bad & ~self._unstable
        self._unstable |= bad
        return new

    # --- state ----------------------------------------------------------------------------------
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

    # --- derived --------------------------------------------------------------------------------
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
        return self._fields["M"]  # MuJoCo Warp's M has C MuJoCo's CSR layout (nC entries)

    # --- parameters -----------------------------------------------------------------------------
    @property
    def gainprm(self) -> np.ndarray:
        return self._gainprm

    @property
    def biasprm(self) -> np.ndarray:
        return self._biasprm

    # --- stepping -------------------------------------------------------------------------------
    @property
    def unstable(self) -> np.ndarray:
        return self._unstable

    def step(self, ctrl: np.ndarray | None = None, nstep: int = 1) -> np.ndarray:
        if ctrl is not None:
            self._ctrl[:] = ctrl
        self.send()
        for _ in range(nstep):
            self.advance()
        return self.receive()

    # --- the device path (env.control_loop=torch, exoplore/envs/torch_control.py) ---------------
    def send(self) -> None:
        """Host -> device: the controls, applied forces and (changed) muscle parameters."""
        self._upload()

    def advance(self) -> None:
        """One physics step of every world on what the device holds (no host copies)."""
        with wp.ScopedDevice(self.device):
            self._advance_once()

    def receive(self) -> np.ndarray:
        """Device -> host: the state and bound fields; returns the worlds that became unstable
        (out of bounds or a buffer overflow) since the last check."""
        self._download()
        return self._check()

    def reset(self, ids, qpos: np.ndarray, qvel: np.ndarray | None = None) -> None:
        ids = _ids(ids, self.nsim)
        if not ids.size:
            return
        qpos = np.broadcast_to(qpos, (len(ids), self.model.nq))
        if not np.isfinite(qpos).all():
            raise ValueError("reset qpos must be finite")
        mask = np.zeros(self.nsim, bool)
        mask[ids] = True
        d = self.wdata
        with wp.ScopedDevice(self.device):
            mjw.reset_data(self.wmodel, d, wp.array(mask, dtype=bool))
        # the host mirrors hold every world's current state: write the reset rows, send all
        self._qpos[ids] = qpos
        self._qvel[ids] = 0.0 if qvel is None else qvel
        self._ctrl[ids] = 0.0
        self._applied[ids] = 0.0
        d.qpos.assign(self._qpos.astype(np.float32))
        d.qvel.assign(self._qvel.astype(np.float32))
        self.forward(ids)
        self._unstable[ids] = False
        self._overflow_seen[ids] = 0

    def forward(self, ids=None) -> None:
        """step1 runs on every world; at an unchanged state it recomputes the same values, so
        ``ids`` only states which worlds changed."""
        if ids is not None:
            _ids(ids, self.nsim)
        self._upload()
        m, d = self.wmodel, self.wdata
        with wp.ScopedDevice(self.device):
            self._keep_acc_sensors(lambda: mjw.step1(m, d))
        self._download()


def _rows(arr: wp.array) -> int:
    return arr.shape[0] if arr.ndim else 0


def _host_shape(arr: wp.array) -> tuple[int, ...]:
    """(N, ...) float64 host shape of a Data array, vector dtypes unrolled (vec3 -> 3)."""
    return (*arr.shape, *getattr(arr.dtype, "_shape_", ()))
