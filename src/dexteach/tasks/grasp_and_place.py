"""Grasp and Place: put the cube into the bucket with two hands (thesis Sec. V-A-1, eq. 21).

The right hand reaches the bucket, the left the 5 cm cube; the reward pays fingertip proximity to each and,
most, the two objects coming together. Success (reference): cube within 0.2 m of the bucket. Fails when a
hand's eq. 20 distance reaches 1.5 m. 500 steps. Observation: 425 dims (bucket and cube poses replace the
handle points); +11 in the thesis layout.
"""

from __future__ import annotations

import mujoco
import torch

from dexteach.sim import objects, rig
from dexteach.sim.pools import PoolSize
from dexteach.tasks import rewards as R
from dexteach.tasks.base import BimanualTask, Quantities
from dexteach.tasks.observations import ObsPlan

TABLE_TOP = 0.6


class GraspAndPlace(BimanualTask):
    """Two hands palm-down over a table; bucket at +y (right hand), cube at -y (left hand)."""

    name = "grasp_and_place"
    episode_length = 500
    object_body = "bucket"
    handle_sites = ("bucket_center", "cube_center")
    #: MuJoCo Warp pools, from C-engine counts with random actions (`dexteach.sim.pools`): pool mean per world
    #: 37.3 at its peak, one world at most 79 contacts, constraint rows (nefc) p99 239, max 375 (``physics=dexteach``).
    #: Today's default, every third step: pool mean / one world / nefc max 38.6 / 45 / 216.
    warp_pool = PoolSize(nconmax=64, njmax=496, ncon_world=128)

    @property
    def reward_range(self) -> tuple[float, float]:  # type: ignore[override]
        """Per-step reward bounds."""
        return (0.0, 12.0) if self.cfg.reward == "thesis" else (0.0, 4.0)

    def build_scene(self, spec: mujoco.MjSpec) -> None:
        """Table, bucket, cube."""
        objects.table(spec, (1.0, 1.0), TABLE_TOP)
        objects.bucket(spec, (0.0, 0.2, TABLE_TOP + 0.0975 / 2))
        objects.cube(spec, (0.0, -0.2, TABLE_TOP + 0.025))

    def placements(self) -> dict[str, rig.HandPlacement]:
        """The reference poses: (0.55, +-0.2, 0.8), palms down, fingers towards the objects."""
        return {
            "right": rig.HandPlacement((0.55, 0.2, 0.8), fingers=(-1, 0, 0), palm=(0, 0, -1)),
            "left": rig.HandPlacement((0.55, -0.2, 0.8), fingers=(-1, 0, 0), palm=(0, 0, -1)),
        }

    def add_sensors(self, spec: mujoco.MjSpec) -> None:
        """Cube pose."""
        rig.add_body_sensors(spec, "cube", velocities=False)

    def extra_obs(self, plan: ObsPlan) -> None:
        """Bucket pose and cube pose (the reference's 425-dim layout)."""
        plan.linear("object/bucket_pose", [*self._sensor("bucket_pos"), *self._sensor("bucket_quat")])
        plan.linear("object/cube_pose", [*self._sensor("cube_pos"), *self._sensor("cube_quat")])

    def reward_terms(self, q: Quantities) -> R.Terms:
        """Eq. 21 (or the reference's coefficient 2)."""
        return R.grasp_and_place(q.dist[:, 0], q.dist[:, 1], self.objects_distance(q), self.cfg.reward)

    @staticmethod
    def objects_distance(q: Quantities) -> torch.Tensor:
        """Distance between the bucket and the cube (the two "handles")."""
        return torch.linalg.vector_norm(q.handles[:, 0] - q.handles[:, 1], dim=-1)

    def failure(self, q: Quantities) -> torch.Tensor:
        """A hand strayed: eq. 20 distance >= 1.5."""
        return (q.dist >= 1.5).any(dim=-1)

    def success(self, q: Quantities) -> torch.Tensor:
        """Cube within 0.2 m of the bucket (the reference's rough success metric)."""
        return self.objects_distance(q) < 0.2
