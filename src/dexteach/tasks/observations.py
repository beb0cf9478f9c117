"""The observation layout: named slices, and one gather plan that fills the linear part in a single op.

The reference full state (Bi-DexHands ``compute_full_state``) per hand is 199 dims: 24 joint positions
rescaled to [-1, 1], 24 joint velocities x 0.2, 24 joint forces x 10, 5 fingertips x (pos, quat, linvel,
angvel), 5 fingertip force/torque x 10, the hand centre, the forearm orientation as Euler xyz and the hand's
26 last actions. Then the object: pose (7), linear velocity, angular velocity x 0.2, and the task's extras
(two handle points -> 417, or bucket and cube poses -> 425). The ``thesis`` layout inserts the goal pose (7)
and the object-to-goal quaternion (4) after the object block (-> 428; 436 for grasp-and-place). The hand
angles are the forearm's rotation since its start pose in the ``default`` layout, the reference's absolute
Euler angles in ``reference`` and ``thesis`` (config ``hand_euler``).

Every entry is ``source[:, index] * scale + offset`` of one concatenated row
``[qpos | qvel | joint forces | sensordata | computed blocks]``, so the whole observation is one gather and
one multiply-add; the few non-linear blocks (Euler angles, last actions, goal entries) are computed by the task
and appended to the row in the order they were declared.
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
    n_computed: int = 0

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
        """Append a block the task computes itself (appended to the source row in declaration order)."""
        self.lin_cols += list(range(self.size, self.size + n))
        self.lin_index += [-(self.n_computed + i + 1) for i in range(n)]  # resolved in finalize()
        self.lin_scale += [1.0] * n
        self.lin_offset += [0.0] * n
        self.n_computed += n
        return self._add(name, n)

    def finalize(self, source_width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(index, scale, offset) per observation column, computed blocks placed after ``source_width``."""
        order = np.argsort(self.lin_cols)
        index = np.asarray(self.lin_index)[order]
        index = np.where(index < 0, source_width - index - 1, index)
        return index, np.asarray(self.lin_scale)[order], np.asarray(self.lin_offset)[order]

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
