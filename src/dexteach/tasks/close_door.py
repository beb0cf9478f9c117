"""Close the Door: swing both open leaves of a double door shut (thesis Sec. V-A-3, eq. 23).

Variants (config ``variant``): ``inward`` (default; the leaves open towards the hands, which push them
closed, the reference's easy DoorCloseInward) and ``outward`` (the leaves open away, the hands must pull the
handle bars, the hard DoorCloseOutward). "Horizontal position" h of eq. 23 is the world y of the two handle
points, which meet when the door is closed. Success: |h_rh - h_lh| < 0.5. Fails when a hand's eq. 20 distance
reaches 1.5 m (inward) or 3 m (outward). 250 steps. 417 dims.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import mujoco
import numpy as np
import torch

from dexteach.sim import objects, rig
from dexteach.sim.pools import PoolSize
from dexteach.tasks import rewards as R
from dexteach.tasks.base import BimanualTask, Quantities
from dexteach.tasks.config import TaskConfig


@dataclass
class DoorConfig(TaskConfig):
    """Close-the-door settings."""

    variant: Literal["inward", "outward"] = "inward"
    """``inward``: push the leaves closed; ``outward``: pull them closed by the handle bars."""
    door_density: float | None = None
    """Leaves and bars, kg/m^3 (``physics``: dexteach 300, 2.23 kg a leaf; reference 500, the URDF's)."""
    door_stiffness: float | None = None
    """Hinge spring towards ``door_spring_target``, N m/rad (dexteach 0; reference 5, the drive the reference
    sets on the door's DOFs, read as acting in DOF_MODE_NONE: the door swings back open when released)."""
    door_spring_target: float = math.pi / 2
    """Where the hinge spring pulls, rad (the reference's position target 1.57: fully open)."""
    door_friction: tuple[float, float] | None = None
    """Sliding friction of (the panels, the bars, posts and rails) (dexteach 0.1, 1; reference 0.1, 0.1)."""
    door_handle_height: float | None = None
    """World height of the handle bars' centres and the handle points, m (dexteach 0.60; reference 0.717
    inward, 0.683 outward)."""
    door_bottom: float | None = None
    """World height of the leaves' lower edge, m (dexteach 0.15; reference 0.219 inward, 0.256 outward)."""

    def physics_values(self) -> dict[str, Any]:
        """The door's physics fields (the reference's from its URDF and task code; docs/simulator.md)."""
        ref, inward = self.physics == "reference", self.variant == "inward"
        return {**super().physics_values(),
                "door_density": 500.0 if ref else 300.0,
                "door_stiffness": 5.0 if ref else 0.0,
                "door_friction": (0.1, 0.1) if ref else (0.1, objects.HAND_FRICTION),
                "door_handle_height": (0.717 if inward else 0.683) if ref else 0.6,
                "door_bottom": (0.219 if inward else 0.256) if ref else 0.15}


class CloseDoor(BimanualTask):
    """A fixed double door in the plane x = 0, both leaves open at 90 degrees; hands beside the handles."""

    name = "close_door"
    config_type = DoorConfig
    episode_length = 250
    transition_scale = 0.5
    orientation_scale = 0.5
    object_body = "door"
    handle_sites = ("door_handle_right", "door_handle_left")
    #: MuJoCo Warp pools, from C-engine counts with random actions (`dexteach.sim.pools`): pool mean per world
    #: 2.9 at its peak, one world at most 19 contacts, constraint rows (nefc) p99 77, max 118 (``physics=dexteach``).
    #: Today's default, every third step: pool mean / one world / nefc max 2.6 / 9 / 78 (both variants).
    warp_pool = PoolSize(nconmax=8, njmax=160, ncon_world=32)
    camera = ((1.7, -1.3, 1.6), (0.3, 0.0, 0.55))

    @property
    def outward(self) -> bool:
        """Whether this is the outward (pull) variant."""
        return self.cfg.variant == "outward"

    @property
    def reward_range(self) -> tuple[float, float]:  # type: ignore[override]
        """Per-step reward bounds."""
        if self.cfg.reward == "thesis":
            return (-0.5, 3.0)
        return (0.0, 7.0) if self.outward else (-1.0, 3.0)

    def build_scene(self, spec: mujoco.MjSpec) -> None:
        """The door (no table)."""
        c = self.cfg
        objects.door(spec, opens_towards=-1.0 if self.outward else 1.0, bottom=c.door_bottom,
                     handle_height=c.door_handle_height, density=c.door_density, friction=c.door_friction,
                     stiffness=c.door_stiffness, spring_target=c.door_spring_target)

    def placements(self) -> dict[str, rig.HandPlacement]:
        """Inward: outside the open leaves, palms facing them; outward: in front of the door.

        Inward sits 0.1 m further back (x) and 6 cm further out (y) than the reference's (0.9, +-0.5, 0.6): there
        our fingertips would start within the reach threshold of the bars (eq. 20 sums 0.37 m), so "reach" would
        be empty (docs/simulator.md, reset distances).
        """
        if self.outward:
            return {
                "right": rig.HandPlacement((0.55, 0.2, 0.6), fingers=(-1, 0, 0), palm=(0, 1, 0)),
                "left": rig.HandPlacement((0.55, -0.2, 0.6), fingers=(-1, 0, 0), palm=(0, -1, 0)),
            }
        return {
            "right": rig.HandPlacement((1.0, 0.56, 0.6), fingers=(-1, 0, 0), palm=(0, -1, 0)),
            "left": rig.HandPlacement((1.0, -0.56, 0.6), fingers=(-1, 0, 0), palm=(0, 1, 0)),
        }

    def reference_placements(self) -> dict[str, rig.HandPlacement]:
        """Outward: ours; inward: the reference's (0.9, +-0.5, 0.6), nearer the bars than ours."""
        if self.outward:
            return self.placements()
        return {
            "right": rig.HandPlacement((0.9, 0.5, 0.6), fingers=(-1, 0, 0), palm=(0, -1, 0)),
            "left": rig.HandPlacement((0.9, -0.5, 0.6), fingers=(-1, 0, 0), palm=(0, 1, 0)),
        }

    def home_qpos(self, qpos0: np.ndarray) -> np.ndarray:
        """Both leaves fully open (pi/2), as the reference resets them."""
        for hand in ("right", "left"):
            qpos0[self.model.jnt_qposadr[self.model.joint(f"door_hinge_{hand}").id]] = math.pi / 2
        return qpos0

    def extra_quantities(self, src: torch.Tensor, q: Quantities) -> dict[str, torch.Tensor]:
        """|h_rh - h_lh|: the horizontal gap between the handle points (eq. 23's term and the success test)."""
        return {"handle_gap": (q.handles[:, 0, 1] - q.handles[:, 1, 1]).abs_()}

    def reward_terms(self, q: Quantities) -> R.Terms:
        """Eq. 23 (or the reference's gated two-hand version)."""
        return R.close_door(q.dist[:, 0], q.dist[:, 1], q.extra["handle_gap"], self.cfg.reward, outward=self.outward)

    def failure(self, q: Quantities) -> torch.Tensor:
        """A hand strayed."""
        return (q.dist >= (3.0 if self.outward else 1.5)).any(dim=-1)

    def success(self, q: Quantities) -> torch.Tensor:
        """The handle points are within 0.5 m of each other horizontally."""
        return q.extra["handle_gap"] < 0.5
