"""The observation layout: named slices, and one gather plan that fills the linear part in a single op.

The reference full state (Bi-DexHands ``compute_full_state``) per hand is 199 dims: 24 joint positions
rescaled to [-1, 1], 24 joint velocities x 0.2, 24 joint forces x 10, 5 fingertips x (pos, quat, linvel,
angvel), 5 fingertip force/torque x 10, the hand centre, the forearm orientation as Euler xyz and the hand's
26 last actions. Then the object: pose (7), linear velocity, angular velocity x 0.2, and the task's extras
(two handle points -> 417, or bucket and cube poses -> 425). The ``thesis`` layout inserts the goal pose (7)
and the object-to-goal quaternion (4) after the object block (-> 428).

Almost every entry is ``source[:, index] * scale + offset`` of one concatenated row
``[qpos | qvel | joint forces | sensordata]``, so the plan is an index, a scale and an offset vector; the few
non-linear entries (Euler angles, last actions, goal difference) are written separately.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class ObsSlice:
    """One named block of the observation vector."""

    name: str
    start: int
    stop: int

    @property
    def size(self) -> int:
        """Number of dims."""
        return self.stop - self.start


@dataclass
class ObsPlan:
    """Builder of the layout: linear entries gathered from the source row, and named non-linear blocks."""

    slices: list[ObsSlice] = field(default_factory=list)
    lin_cols: list[int] = field(default_factory=list)
    lin_index: list[int] = field(default_factory=list)
    lin_scale: list[float] = field(default_factory=list)
    lin_offset: list[float] = field(default_factory=list)
    size: int = 0

    def linear(self, name: str, index: np.ndarray, scale: float | np.ndarray = 1.0,
               offset: float | np.ndarray = 0.0) -> None:
        """Append a block filled with ``source[:, index] * scale + offset``."""
        index = np.asarray(index, dtype=np.int64).ravel()
        n = index.size
        self.lin_cols += list(range(self.size, self.size + n))
        self.lin_index += index.tolist()
        self.lin_scale += np.broadcast_to(np.asarray(scale, float), (n,)).tolist()
        self.lin_offset += np.broadcast_to(np.asarray(offset, float), (n,)).tolist()
        self._add(name, n)

    def block(self, name: str, n: int) -> ObsSlice:
        """Append a block the task writes itself; returns its slice."""
        return self._add(name, n)

    def _add(self, name: str, n: int) -> ObsSlice:
        s = ObsSlice(name, self.size, self.size + n)
        self.slices.append(s)
        self.size += n
        return s

    def table(self) -> str:
        """A Markdown table of the layout, for the docs."""
        rows = ["| dims | name | size |", "|---|---|---|"]
        rows += [f"| {s.start}-{s.stop - 1} | {s.name} | {s.size} |" for s in self.slices]
        return "\n".join(rows)
