"""Open the Scissor: spread the two handles of closed scissors (thesis Sec. V-A-2, eq. 22).

The left hand holds the fixed half, the right hand pushes the moving half about the vertical hinge; the
reward pays the hinge angle theta (closed -0.59 rad, limits [-0.597, 0.4]). Success: theta > -0.3 rad.
Fails when a hand's eq. 20 distance reaches 1.75 m. 150 steps. 417 dims.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import mujoco
import torch

from dexteach.sim import objects, rig
from dexteach.sim.pools import PoolSize
from dexteach.tasks import rewards as R
from dexteach.tasks.base import BimanualTask, Quantities
from dexteach.tasks.config import TaskConfig

TABLE_TOP = 0.6
PIVOT = (-0.05, 0.0, TABLE_TOP + 0.006)
#: The reference scissors' pivot: where the PartNet hinge sits with the object's root at (0, 0, 0.6), yaw 1.57,
#: raised 7.8 mm so that the scissors rest on the table (the reference starts them half inside it).
REFERENCE_PIVOT = (-0.069825, -0.00342, TABLE_TOP + objects.REFERENCE_SCISSORS_LOWEST + 0.0002)
#: ``scissors_geometry`` -> (the builder, where its pivot sits)
GEOMETRIES = {"dexteach": (objects.scissors, PIVOT), "reference": (objects.scissors_reference, REFERENCE_PIVOT)}


@dataclass
class ScissorsConfig(TaskConfig):
    """Open-the-scissors settings."""

    scissors_mass: float | None = None
    """Total mass, kg (``physics``: dexteach 0.114, density 500 on our primitives; reference 0.208, density 500
    on the PartNet hulls)."""
    scissors_hinge_damping: float | None = None
    """Hinge damping, N m s/rad (dexteach 0.02; reference 0: its URDF joint has no dynamics)."""
    scissors_geometry: Literal["dexteach", "reference"] = "reference"
    """``reference`` (the default since 2026-12-23): Bi-DexHands' PartNet scissors as fitted boxes (0.51 m,
    handle rings about 0.22 x 0.12 m, its reward points 0.29 m from the pivot,
    `dexteach.sim.objects.scissors_reference`), the hands starting where the reference's do; ``dexteach``: the
    scissors of earlier builds (0.40 m, handle plates 0.11 x 0.06 m, reward points 0.166 m from the pivot), the
    hands 8 cm closer together over them. Not part of ``physics``: geometry."""

    def physics_values(self) -> dict[str, Any]:
        """The scissors' physics fields (the dexteach mass: density 500 on the chosen geometry)."""
        ref = self.physics == "reference"
        builder = GEOMETRIES[self.scissors_geometry][0] if self.scissors_geometry in GEOMETRIES else objects.scissors
        return {**super().physics_values(), "scissors_mass": 0.208 if ref else objects.nominal_mass(builder),
                "scissors_hinge_damping": 0.0 if ref else 0.02}


class OpenScissors(BimanualTask):
    """Scissors lying flat with their handles towards the two palm-down hands."""

    name = "open_scissors"
    config_type = ScissorsConfig
    episode_length = 150
    object_body = "scissors"
    handle_sites = ("scissors_handle_right", "scissors_handle_left")
    #: MuJoCo Warp pools, from C-engine counts with random actions (`dexteach.sim.pools`): pool mean per world
    #: 11.0 at its peak, one world at most 35 contacts, constraint rows (nefc) p99 123, max 202 (``physics=dexteach``).
    #: Today's default, every third step: pool mean / one world / nefc max 8.0 / 15 / 94 (reference scissors).
    warp_pool = PoolSize(nconmax=24, njmax=272, ncon_world=56)
    reward_range = (-1.5, 6.95)

    def build_scene(self, spec: mujoco.MjSpec) -> None:
        """Narrow table and the scissors."""
        objects.table(spec, (0.5, 1.0), TABLE_TOP)
        builder, pivot = GEOMETRIES[self.cfg.scissors_geometry]
        builder(spec, pivot, mass=self.cfg.scissors_mass, hinge_damping=self.cfg.scissors_hinge_damping)

    def placements(self) -> dict[str, rig.HandPlacement]:
        """Palms down over the handles: the reference's poses over its rings, 8 cm closer over our plates."""
        if self.cfg.scissors_geometry == "reference":
            return self.reference_placements()
        return {
            "right": rig.HandPlacement((0.55, 0.12, 0.8), fingers=(-1, 0, 0), palm=(0, 0, -1)),
            "left": rig.HandPlacement((0.55, -0.12, 0.8), fingers=(-1, 0, 0), palm=(0, 0, -1)),
        }

    def reference_placements(self) -> dict[str, rig.HandPlacement]:
        """The reference's (0.55, +-0.2, 0.8), 8 cm further out than ours (over its larger handle rings)."""
        return {
            "right": rig.HandPlacement((0.55, 0.2, 0.8), fingers=(-1, 0, 0), palm=(0, 0, -1)),
            "left": rig.HandPlacement((0.55, -0.2, 0.8), fingers=(-1, 0, 0), palm=(0, 0, -1)),
        }

    def _resolve(self) -> None:
        super()._resolve()
        self._hinge_q = int(self.model.jnt_qposadr[self.model.joint("scissors_hinge").id])

    def extra_quantities(self, src: torch.Tensor, q: Quantities) -> dict[str, torch.Tensor]:
        """The hinge angle theta."""
        return {"angle": src[:, self._hinge_q]}

    def reward_terms(self, q: Quantities) -> R.Terms:
        """Eq. 22 (or the reference's gated opening)."""
        return R.open_scissors(q.dist[:, 0], q.dist[:, 1], q.extra["angle"], self.cfg.reward)

    def failure(self, q: Quantities) -> torch.Tensor:
        """A hand strayed: eq. 20 distance >= 1.75."""
        return (q.dist >= 1.75).any(dim=-1)

    def success(self, q: Quantities) -> torch.Tensor:
        """Opened past -0.3 rad."""
        return q.extra["angle"] > -0.3
