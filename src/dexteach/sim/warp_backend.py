"""MuJoCo Warp backend: ``num_envs`` worlds of one model stepped by ``mujoco_warp`` on a GPU (or Warp's CPU device).

Implements the `dexteach.sim.backend.Backend` protocol with the same field names as `CBackend`. Every field is a
zero-copy ``wp.to_torch`` view of an ``mjw.Data`` array (float32, shape (num_envs, ...)), so the task layer's
torch ops read and write the simulator's memory directly on the env's device; nothing crosses to the host on the
common step path:

- ``step(nstep)`` replays one captured Warp graph (``nstep`` physics steps plus clearing the overflow flags) where
  the device allows it (CUDA, and Warp's CPU device, where replay is bit-identical to plain stepping);
- resets and ``write_rows`` are torch index/mask writes on the device; the one-row start state is moved to the
  device once and cached;
- pool overflow (contacts beyond ``naconmax``, constraint rows beyond ``njmax``: MuJoCo Warp then goes on with
  wrong physics) is read per world from ``d.overflow`` after every step by `overflow`; a warning is issued once.

Pool sizes: MuJoCo Warp allocates contacts and constraint rows up front; the constructor takes a
`dexteach.sim.pools.PoolSize` (each task declares its own, measured ones; default `DEFAULT_POOL`), overridden by
its ``nconmax``/``njmax``/``naconmax`` arguments or the environment variables ``DEXTEACH_WARP_NCONMAX``,
``DEXTEACH_WARP_NJMAX`` and ``DEXTEACH_WARP_NACONMAX``.

Model: the backend steps a copy of the task's model with ``mjDSBL_NATIVECCD`` set, which in MuJoCo Warp only
switches box-box pairs from its convex (CCD) collider to the primitive one the C engine uses (it measurably brings
the two engines closer); ``self.model`` stays the task's model (rendering, `data`).
"""

from __future__ import annotations

import contextlib
import copy
import math
import warnings

import mujoco
import numpy as np
import torch

from dexteach.errors import DexteachError
from dexteach.sim.backend import OUTPUT_FIELDS, STATE_FIELDS
from dexteach.sim.pools import DEFAULT_POOL, PoolSize

try:  # optional extra: pip install 'dexteach[warp]'
    import mujoco_warp as mjw
    import warp as wp
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise DexteachError(
        f"backend='warp' needs the optional MuJoCo Warp extra (pip install 'dexteach[warp]'): {exc}"
    ) from exc

# one "Module ... load" line per kernel module otherwise (warp 1.19 reads log_level; older versions quiet)
wp.config.quiet = True
if hasattr(wp, "LOG_WARNING"):
    wp.config.log_level = wp.LOG_WARNING


def _devices(device: str | torch.device) -> tuple[torch.device, wp.Device]:
    tdev = torch.device(device)
    if tdev.type == "cuda":
        if not torch.cuda.is_available() or wp.get_cuda_device_count() == 0:
            raise DexteachError(f"device={str(device)!r}: no CUDA device visible to torch and warp (use device='cpu')")
        if tdev.index is None:
            tdev = torch.device("cuda", torch.cuda.current_device())
    elif tdev.type != "cpu":
        raise DexteachError(f"the warp backend runs on 'cuda' or 'cpu', got device={str(device)!r}")
    return tdev, wp.get_device("cpu" if tdev.type == "cpu" else f"cuda:{tdev.index}")


class WarpBackend:
    """MuJoCo Warp over ``num_envs`` worlds on ``device`` (float32); see the module docstring."""

    #: The task layer computes in the backend's dtype (the C backend is float64).
    dtype = torch.float32
    #: Finished envs are reset with device-side masks (`write_rows_masked`) instead of index lists.
    masked_resets = True

    def __init__(self, model: mujoco.MjModel, num_envs: int, *, device: str | torch.device = "cuda",
                 pool: PoolSize | None = None, nconmax: int | None = None, njmax: int | None = None,
                 naconmax: int | None = None, graph: bool | None = None, native_ccd: bool = False,
                 warn_every: int = 50) -> None:
        """Upload ``model`` and allocate ``num_envs`` worlds with the pools ``pool`` (default `DEFAULT_POOL`).

        ``graph``: capture the step (default: on, on every device); ``native_ccd=True`` keeps MuJoCo Warp's
        default convex box-box collider; ``warn_every``: control steps between host checks for the overflow
        warning (the per-step overflow mask itself never syncs).
        """
        self.model = model
        self.num_envs = int(num_envs)
        self.device, self.wp_device = _devices(device)
        self.nthread = 1  # the physics runs in Warp kernels, not on a host thread pool (Warp's CPU device: 1 core)
        pool = pool or DEFAULT_POOL
        self.nconmax, self.njmax, self.naconmax = pool.resolve(self.num_envs, nconmax, njmax, naconmax)
        self.graph = True if graph is None else bool(graph)
        self.warn_every = max(1, int(warn_every))
        mjm = copy.copy(model)
        if not native_ccd:
            mjm.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_NATIVECCD)
        self._mjm = mjm
        self._is_cuda = self.device.type == "cuda"
        with self._scope():
            self._m = mjw.put_model(mjm)
            self._m.opt.warn_overflow = 0  # no per-world kernel printf: `overflow` reports, and warns once
            self._d = self._make_data(self.num_envs)
            self._views: dict[str, torch.Tensor] = {}
            for f in STATE_FIELDS + OUTPUT_FIELDS:
                self._views[f] = wp.to_torch(getattr(self._d, f))
            self._overflow_flags = wp.to_torch(self._d.overflow)  # (N,) int32 OverflowType bits, sticky in MJW
            self._keys = torch.full((self.num_envs,), -1, dtype=torch.int32, device=self.device)
            self._keys_wp = wp.from_torch(self._keys)  # keeps a reference to the torch buffer
        self._graphs: dict[int, wp.Graph] = {}
        self._cap_stream = wp.Stream(self.wp_device) if (self._is_cuda and self.graph) else None
        self._row_cache: tuple[int, dict[str, np.ndarray], dict[str, torch.Tensor]] | None = None
        self.overflow_total = torch.zeros((), dtype=torch.long, device=self.device)
        self._overflow_calls = 0
        self._warned = False
        self.reset_to_key(torch.arange(self.num_envs, device=self.device), -1)

    # ---- plumbing ---------------------------------------------------------------------------------------------
    def _make_data(self, nworld: int):  # -> mjw.Data
        nacon = self.naconmax if nworld == self.num_envs else max(self.nconmax, self.naconmax // self.num_envs)
        return mjw.make_data(self._mjm, nworld=nworld, nconmax=self.nconmax, njmax=self.njmax, naconmax=nacon)

    def _torch_stream(self) -> wp.Stream:
        return wp.stream_from_torch(torch.cuda.current_stream(self.device))

    def _scope(self):
        """Device scope, and on CUDA torch's current stream, so warp work is ordered with torch's."""
        stack = contextlib.ExitStack()
        stack.enter_context(wp.ScopedDevice(self.wp_device))
        if self._is_cuda:
            stack.enter_context(wp.ScopedStream(self._torch_stream()))
        return stack

    def _capture(self, nstep: int) -> wp.Graph:
        # load every kernel module first on a 1-world scratch Data (kernels are specialised per model, not nworld),
        # so the capture records launches only and the real worlds' state is untouched
        with self._scope():
            scratch = self._make_data(1)
            mjw.step(self._m, scratch)
        with contextlib.ExitStack() as stack:
            stack.enter_context(wp.ScopedDevice(self.wp_device))
            if self._cap_stream is not None:  # CUDA: capture on our own stream (torch's may be the legacy default)
                stack.enter_context(wp.ScopedStream(self._cap_stream))
            cap = stack.enter_context(wp.ScopedCapture(device=self.wp_device))
            self._d.overflow.zero_()
            for _ in range(nstep):
                mjw.step(self._m, self._d)
        return cap.graph

    # ---- the Backend protocol ---------------------------------------------------------------------------------
    def field(self, name: str) -> torch.Tensor:
        """Zero-copy (num_envs, ...) float32 view on ``self.device``; live across steps."""
        try:
            return self._views[name]
        except KeyError:
            raise KeyError(f"no field {name!r}; fields: {', '.join(self._views)}") from None

    def step(self, nstep: int) -> None:
        """Advance all worlds ``nstep`` physics steps; the overflow flags then describe exactly these steps."""
        nstep = int(nstep)
        if not self.graph:
            with self._scope():
                self._d.overflow.zero_()
                for _ in range(nstep):
                    mjw.step(self._m, self._d)
            return
        g = self._graphs.get(nstep)
        if g is None:
            g = self._graphs[nstep] = self._capture(nstep)
        if self._is_cuda:
            ts = self._torch_stream()
            self._cap_stream.wait_stream(ts)  # device-side ordering with torch's writes (ctrl, xfrc, resets)
            wp.capture_launch(g, stream=self._cap_stream)
            ts.wait_stream(self._cap_stream)
        else:
            wp.capture_launch(g)

    def overflow(self) -> torch.Tensor:
        """(N,) bool: worlds whose last `step` overflowed a pool (their physics is wrong and they should be reset).

        A contact-pool overflow flags every world (the pool is shared, so any world may have lost contacts).
        Counts accumulate on the device in ``overflow_total``; the host looks every ``warn_every`` calls and
        warns once.
        """
        over = self._overflow_flags != 0
        self.overflow_total += over.sum()
        self._overflow_calls += 1
        if not self._warned and (self._overflow_calls == 1 or self._overflow_calls % self.warn_every == 0):
            n = int(self.overflow_total)  # host sync, only every warn_every steps
            if n:
                self._warned = True
                flags = mjw.OverflowType(self._flags_union())
                warnings.warn(
                    f"MuJoCo Warp pool overflow ({flags!r}) in {n} env-steps so far (nconmax={self.nconmax}, "
                    f"naconmax={self.naconmax}, njmax={self.njmax}): those envs had wrong physics and were reset; "
                    "raise the pools (WarpBackend(nconmax=..., njmax=...) or DEXTEACH_WARP_NCONMAX / "
                    "DEXTEACH_WARP_NJMAX). Counted per step in info['overflow'].",
                    RuntimeWarning,
                    stacklevel=2,
                )
        return over

    def _flags_union(self) -> int:
        out = 0
        for v in torch.unique(self._overflow_flags).tolist():
            out |= int(v)
        return out

    def _forward(self, ids: torch.Tensor | None) -> None:
        """Recompute derived fields; with ``ids`` only those worlds' exposed outputs change (mjw.forward is all)."""
        keep = None
        if ids is not None:
            keep = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
            keep[ids] = False
            saved = {f: self._views[f][keep].clone() for f in OUTPUT_FIELDS}
        with self._scope():
            mjw.forward(self._m, self._d)
        if keep is not None:
            for f, v in saved.items():
                self._views[f][keep] = v

    def reset_to_key(self, ids: torch.Tensor, key: int) -> None:
        """Keyframe reset of ``ids`` on the device (``key < 0``: model defaults), with derived fields for them."""
        ids = torch.as_tensor(ids, device=self.device).long()
        if ids.numel() == 0:
            return
        with self._scope():
            if key < 0:
                mask = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
                mask[ids] = True
                mjw.reset_data(self._m, self._d, wp.from_torch(mask))
            else:
                self._keys.fill_(-1)
                self._keys[ids] = int(key)
                mjw.reset_data_keyframe(self._m, self._d, self._keys_wp)
        self._forward(None if ids.numel() == self.num_envs else ids)

    def _rows(self, rows: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        # the task passes the same start-state dict every time: move it to the device once
        if self._row_cache is None or self._row_cache[0] != id(rows) or self._row_cache[1] is not rows:
            dev = {f: torch.as_tensor(np.asarray(rows[f]), dtype=self.dtype).to(self.device) for f in STATE_FIELDS}
            self._row_cache = (id(rows), rows, dev)
        return self._row_cache[2]

    def write_rows(self, ids: torch.Tensor, rows: dict[str, np.ndarray]) -> None:
        """Overwrite the state of envs ``ids`` with one state row (index writes on the device; no engine call)."""
        ids = torch.as_tensor(ids, device=self.device).long()
        for f, row in self._rows(rows).items():
            self._views[f][ids] = row

    def write_rows_masked(self, mask: torch.Tensor, rows: dict[str, np.ndarray]) -> None:
        """`write_rows` for the envs where the (N,) bool ``mask`` is set, without a host sync (``torch.where``)."""
        for f, row in self._rows(rows).items():
            v = self._views[f]
            m = mask.view((-1,) + (1,) * (v.dim() - 1))
            v.copy_(torch.where(m, row.expand_as(v), v))

    def get_state(self) -> dict[str, np.ndarray]:
        """Host copies (float32) of all state fields (``.copy()``: on Warp's CPU device ``numpy()`` is a view)."""
        return {f: self._views[f].detach().cpu().numpy().copy() for f in STATE_FIELDS}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Write all state fields (any float dtype, e.g. a C-engine state) and recompute derived fields."""
        for f in STATE_FIELDS:
            self._views[f].copy_(torch.as_tensor(np.asarray(state[f])).to(self.device, self.dtype))
        self._forward(None)

    def data(self, env: int) -> mujoco.MjData:
        """One env as a (C engine) ``MjData`` with derived fields computed, for rendering and debugging."""
        d = mujoco.MjData(self.model)
        for f in STATE_FIELDS:
            val = self._views[f][env].detach().cpu().double().numpy()
            if f == "time":
                d.time = float(val)
            else:
                getattr(d, f)[...] = val.reshape(getattr(d, f).shape)
        mujoco.mj_forward(self.model, d)
        return d

    # ---- introspection ------------------------------------------------------------------------------------------
    def warp_array(self, name: str) -> wp.array:
        """The MuJoCo Warp data array behind ``field(name)`` (same memory), for Warp kernels and zero-copy checks."""
        self.field(name)  # an unknown name: field's KeyError, with the list of fields
        return getattr(self._d, name)

    def contact_stats(self) -> dict[str, int]:
        """Pool use of the last step (host sync): contacts in the pool, most constraint rows in one world."""
        nacon = int(wp.to_torch(self._d.nacon)[0])
        nefc = wp.to_torch(self._d.nefc)
        return {"nacon": nacon, "naconmax": self.naconmax, "nefc_max": int(nefc.max()), "njmax": self.njmax,
                "ncon_per_world": math.ceil(nacon / self.num_envs)}
