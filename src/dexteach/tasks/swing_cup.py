"""Swing the Cup: hold the two handles and turn the cup about the vertical (thesis Sec. V-A-4, eq. 24).

The goal is the start orientation turned by 90 degrees about z (the thesis's text) or by 180 degrees (the
reference code's goal, the default with ``reward="bidexhands"``); ``goal_angle_deg`` overrides either.
rot = 2 asin(|xyz(q_cup * conj(q_goal))|). Success: rot < 0.785 rad. Fails when the cup falls (z <= 0.3 m).
300 steps. 417 dims.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import torch

from dexteach.sim import objects, rig
from dexteach.sim.math import mul_right, quat_angle, quat_conj, right_matrix
from dexteach.sim.pools import PoolSize
from dexteach.tasks import rewards as R
from dexteach.tasks.base import BimanualTask, Quantities
from dexteach.tasks.config import TaskConfig

TABLE_TOP = 0.6


@dataclass
class CupConfig(TaskConfig):
    """Swing-the-cup settings."""

    goal_angle_deg: float = 0.0
    """Goal turn about z in degrees; 0 = 90 (thesis reward) or 180 (bidexhands reward)."""
    cup_mass: float | None = None
    """Total mass, kg (``physics``: dexteach 0.464, density 500 on our primitives; reference 1.125, density 500
    on every PartNet hull, overlapping ones and the lid included)."""

    def physics_values(self) -> dict[str, Any]:
        """The cup's physics fields."""
        ref = self.physics == "reference"
        return {**super().physics_values(), "cup_mass": 1.125 if ref else objects.nominal_mass(objects.cup)}


class SwingCup(BimanualTask):
    """A two-handled mug on a small pedestal; the hands start beside the handles, palms facing each other."""

    name = "swing_cup"
    config_type = CupConfig
    episode_length = 300
    transition_scale = 0.1
    orientation_scale = 0.1
    object_body = "cup"
    handle_sites = ("cup_handle_right", "cup_handle_left")
    #: MuJoCo Warp pools, from C-engine counts with random actions (`dexteach.sim.pools`): pool mean per world
    #: 8.0 at its peak, one world at most 17 contacts, constraint rows (nefc) p99 91, max 116 (``physics=dexteach``).
    #: Today's default, every third step: pool mean / one world / nefc max 6.6 / 12 / 78.
    warp_pool = PoolSize(nconmax=16, njmax=160, ncon_world=32)
    reward_range = (-3.0, 49.0)
    camera = ((-0.55, -0.45, 1.0), (0.1, 0.0, 0.66))

    @property
    def goal_angle(self) -> float:
        """The goal turn in radians."""
        deg = self.cfg.goal_angle_deg or (90.0 if self.cfg.reward == "thesis" else 180.0)
        return math.radians(deg)

    def build_scene(self, spec: mujoco.MjSpec) -> None:
        """Pedestal table and cup."""
        objects.table(spec, (0.3, 0.3), TABLE_TOP)
        objects.cup(spec, (0.0, 0.0, TABLE_TOP), mass=self.cfg.cup_mass)

    def placements(self) -> dict[str, rig.HandPlacement]:
        """Beside and above the handles, fingers towards -x, palms facing the cup.

        Eq. 20 sums ~0.9 m at reset (the reference's (0.35, +-0.2, 0.8) gives 1.1-1.2 m on our cup; the earlier
        (0.45, +-0.15, 0.70/0.74) gave 0.6 m, too close to the 0.5 m reach threshold; docs/simulator.md).
        """
        return {
            "right": rig.HandPlacement((0.45, 0.18, 0.76), fingers=(-1, 0, 0), palm=(0, -1, 0)),
            "left": rig.HandPlacement((0.45, -0.18, 0.80), fingers=(-1, 0, 0), palm=(0, 1, 0)),
        }

    def reference_placements(self) -> dict[str, rig.HandPlacement]:
        """The reference's (0.35, +-0.2, 0.8), closer to the cup and higher than ours."""
        return {
            "right": rig.HandPlacement((0.35, 0.2, 0.8), fingers=(-1, 0, 0), palm=(0, -1, 0)),
            "left": rig.HandPlacement((0.35, -0.2, 0.8), fingers=(-1, 0, 0), palm=(0, 1, 0)),
        }

    def goal_pose(self) -> np.ndarray:
        """Start position, start orientation turned by the goal angle about z."""
        q = np.zeros(4)
        turn = np.array([math.cos(self.goal_angle / 2), 0, 0, math.sin(self.goal_angle / 2)])
        mujoco.mju_mulQuat(q, turn, self._home_obj_pose[3:])
        return np.concatenate([self._home_obj_pose[:3], q])

    @functools.cached_property
    def _goal_conj(self) -> torch.Tensor:
        """`right_matrix` of the goal orientation's conjugate, built once (float64, then the backend dtype)."""
        goal = torch.as_tensor(self.goal_pose()[3:], dtype=torch.float64, device=self.device).to(self._dtype)
        return right_matrix(quat_conj(goal))

    def extra_quantities(self, src: torch.Tensor, q: Quantities) -> dict[str, torch.Tensor]:
        """The remaining angle to the goal orientation (`dexteach.sim.math.quat_angle_to`)."""
        return {"rot": quat_angle(mul_right(q.obj_quat, self._goal_conj))}

    def reward_terms(self, q: Quantities) -> R.Terms:
        """Eq. 24 (or the reference's gated orientation bonus)."""
        return R.swing_cup(q.dist[:, 0], q.dist[:, 1], q.extra["rot"], self.cfg.reward)

    def failure(self, q: Quantities) -> torch.Tensor:
        """The cup fell off the pedestal."""
        return q.obj_pos[:, 2] <= 0.3

    def success(self, q: Quantities) -> torch.Tensor:
        """Within 45 degrees of the goal orientation."""
        return q.extra["rot"] < 0.785
