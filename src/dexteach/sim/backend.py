"""Stepping backends: the only place that calls a physics engine.

A backend owns ``num_envs`` copies of one compiled ``MjModel`` and exposes the MuJoCo data fields the tasks
read as live ``(num_envs, ...)`` torch tensors (named, engine-independent). Task code never calls MuJoCo
directly; a second backend (MuJoCo Warp on a GPU) implements the same small interface.

``CBackend`` steps the C engine with ``mujoco.batch`` on a native thread pool; its fields are zero-copy torch
views of the batch's float64 arrays, so reading an observation costs one gather, never an ``mj_forward``.
The batch is persistent and each step ends with the position and velocity stages at the new state
(``mjSTAGE_VEL``, free in a persistent batch: the next step continues from them), so positions, velocities
and their sensors are current; acceleration-stage outputs (force/torque sensors, constraint and actuator
forces) describe the last substep, as after ``mj_step``.
"""

from __future__ import annotations

from itertools import pairwise
from typing import Protocol, runtime_checkable

import mujoco
import mujoco.batch
import numpy as np
import torch

from dexteach.threads import available_cores

#: MjData fields that make up a simulation's state (written by resets and ``set_state``).
STATE_FIELDS: tuple[str, ...] = (
    "qpos", "qvel", "act", "ctrl", "qacc_warmstart", "xfrc_applied", "qfrc_applied", "time",
)  # fmt: skip
#: Derived fields the tasks read after a step.
OUTPUT_FIELDS: tuple[str, ...] = ("sensordata", "qfrc_actuator", "qfrc_constraint")


_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)


@runtime_checkable
class Backend(Protocol):
    """What the task layer (and rendering, demos, benchmarks) needs from a physics engine.

    ``tests/sim/test_backend_protocol.py`` checks that both backends implement every member and that ``src/``
    reads nothing else from a backend.
    """

    model: mujoco.MjModel
    num_envs: int
    device: torch.device
    dtype: torch.dtype
    """Float dtype of the fields; the task layer computes in it (C: float64, Warp: float32)."""
    nthread: int
    """Host threads stepping the physics (benchmarks report it)."""
    masked_resets: bool
    """Finished envs are reset with `write_rows_masked` (no host sync) instead of `write_rows` with indices."""

    def field(self, name: str) -> torch.Tensor:
        """Live (num_envs, ...) tensor over a state or output field."""
        ...

    def step(self, nstep: int) -> None:
        """Advance every env by ``nstep`` physics steps (controls and applied wrenches already written)."""
        ...

    def overflow(self) -> torch.Tensor | None:
        """(N,) bool: envs whose last `step` overflowed a fixed engine buffer (wrong physics); None: never."""
        ...

    def reset_to_key(self, ids: torch.Tensor, key: int) -> None:
        """Reset envs ``ids`` to keyframe ``key`` and make derived fields current."""
        ...

    def write_rows(self, ids: torch.Tensor, rows: dict[str, np.ndarray]) -> None:
        """Overwrite the state of envs ``ids`` with one state (a `get_state` row).

        Derived fields stay stale until the next step, which starts from it exactly as after a reset.
        """
        ...

    def write_rows_masked(self, mask: torch.Tensor, rows: dict[str, np.ndarray]) -> None:
        """`write_rows` for the envs where the (N,) bool ``mask`` is set."""
        ...

    def get_state(self) -> dict[str, np.ndarray]:
        """A copy of every env's full state."""
        ...

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Restore a state from `get_state`, including derived fields."""
        ...

    def data(self, env: int) -> mujoco.MjData:
        """One env as an ``MjData`` with derived fields computed (for rendering and debugging)."""
        ...


def _row_layout(state: np.ndarray, fields: dict[str, np.ndarray]) -> dict[str, tuple[int, int]] | None:
    """Each field's column range in the batch's (N, nstate) state rows, or None if they do not tile the row.

    Read from where the bound views start in memory (a state field is a view of the rows), so nothing depends on
    the batch's internals; a layout that does not tile exactly falls back to per-field writes.
    """
    base, item = state.__array_interface__["data"][0], state.itemsize
    spans = {}
    for f, a in fields.items():
        per_env = int(np.prod(a.shape[1:], dtype=np.int64))
        if per_env == 0:  # e.g. act without actuator states: nothing to write
            continue
        lo = (a.__array_interface__["data"][0] - base) // item
        spans[f] = (int(lo), int(lo) + per_env)
    cols = sorted(spans.values())
    tiled = cols[0][0] == 0 and cols[-1][1] == state.shape[1] and all(a[1] == b[0] for a, b in pairwise(cols))
    return spans if tiled and state.flags.writeable and state.dtype == np.float64 else None


def default_threads() -> int:
    """Threads for the physics pool: the CPUs this process may use."""
    return available_cores()


class CBackend:
    """MuJoCo's C engine over ``mujoco.batch.Batch`` (float64, CPU)."""

    dtype = torch.float64
    #: Resets go by index (`write_rows`): the envs' rows are host memory, so a mask would only add work.
    masked_resets = False

    def __init__(self, model: mujoco.MjModel, num_envs: int, *, nthread: int | None = None,
                 current_sensors: bool = True) -> None:
        self.model = model
        self.num_envs = int(num_envs)
        self.device = torch.device("cpu")
        self.nthread = nthread or default_threads()
        # persistent + mjSTAGE_VEL: fields current after each step; plain: one substep behind, 6-16 % faster
        self._stage = _VEL if current_sensors else 0
        self._batch = mujoco.batch.Batch(model, self.num_envs, nthread=self.nthread, persistent=current_sensors)
        self._np = {f: self._batch.bind(f) for f in STATE_FIELDS + OUTPUT_FIELDS}
        self._views = {f: torch.from_numpy(a) for f, a in self._np.items() if a.flags.writeable}
        self._batch.reset()
        self._layout = _row_layout(self._batch.state, {f: self._np[f] for f in STATE_FIELDS})
        self._row_of: tuple[dict[str, np.ndarray], np.ndarray] | None = None  # (rows, as one state row)

    def field(self, name: str) -> torch.Tensor:
        """Zero-copy view; output fields are refreshed in place after every engine call."""
        view = self._views.get(name)
        if view is None:
            arr = self._np[name]
            # read-only outputs: a torch view shares memory; torch warns on non-writeable arrays, so flip the
            # flag on our own view object only (the batch rewrites the buffer, we never write to it)
            arr = arr.view()
            arr.flags.writeable = True
            view = self._views[name] = torch.from_numpy(arr)
        return view

    def step(self, nstep: int) -> None:
        """Advance all envs; instabilities are reset by MuJoCo itself and show up as a rewound ``time``."""
        self._batch.step(None, nstep, self._stage)

    def overflow(self) -> None:
        """Never: the C engine grows its contact and constraint buffers as needed."""
        return None

    def reset_to_key(self, ids: torch.Tensor, key: int) -> None:
        """Keyframe reset of ``ids`` with its forward pass, in one engine call (the cheapest reset)."""
        idx = ids.cpu().numpy().astype(np.int64)
        if idx.size:
            self._batch.reset(idx, keyframe=key)

    def write_rows(self, ids: torch.Tensor, rows: dict[str, np.ndarray]) -> None:
        """Plain array writes into the batch's state rows: no engine call.

        When the state fields tile the batch's state row (they do for every model here), ``rows`` is packed into
        one such row once (cached while the same dict comes back: the start state at every auto-reset) and
        written with one indexed assignment instead of one per field.
        """
        idx = ids.cpu().numpy()
        if self._layout is None:
            for f in STATE_FIELDS:
                self._np[f][idx] = rows[f]
            return
        if self._row_of is None or self._row_of[0] is not rows:
            row = np.empty(self._batch.state.shape[1])
            for f, (lo, hi) in self._layout.items():
                row[lo:hi] = np.asarray(rows[f], dtype=np.float64).reshape(-1)
            self._row_of = (rows, row)
        self._batch.state[idx] = self._row_of[1]

    def write_rows_masked(self, mask: torch.Tensor, rows: dict[str, np.ndarray]) -> None:
        """`write_rows` for the envs where the (N,) bool ``mask`` is set."""
        self.write_rows(mask.nonzero().flatten(), rows)

    def get_state(self) -> dict[str, np.ndarray]:
        """Copies of all state fields."""
        return {f: np.array(self._np[f], copy=True) for f in STATE_FIELDS}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Write all state fields back and recompute derived fields."""
        for f in STATE_FIELDS:
            self._np[f][...] = state[f]
        self._batch.forward(None)

    def data(self, env: int) -> mujoco.MjData:
        """One env as an ``MjData`` with derived fields computed (for rendering and debugging)."""
        d = self._batch.get_data(env)
        mujoco.mj_forward(self.model, d)
        return d

