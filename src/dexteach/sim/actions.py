"""The 52-d action of the two-hand rig: its layout, the unit <-> ctrl-range map and the base wrench scales.

One owner for these facts: the tasks apply actions with it (`BimanualTask.apply_actions`), the demo recorder
composes actions and tunes its base PD from it. The dimension counts themselves are `constants.BASE_DIMS`,
`constants.HAND_ACTION_DIMS` and `constants.ACTION_DIM`.

Every dim is a unit in [-1, 1]. Per hand (right hand first) 26 dims: `FORCE` world-frame base force, `TORQUE`
world-frame base torque, `JOINTS` targets of the 20 actuated joints (`constants.ACTUATED` order). A joint unit
maps linearly onto its actuator's ctrl range (-1 -> lower, +1 -> upper). A base unit is scaled as the reference
(Bi-DexHands) does: force = a x `force_scale(transition_scale)` N, torque = a x `torque_scale(orientation_scale)`
N m. Numpy only (no MuJoCo, no torch), so the light `dexteach.demos` can import it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dexteach.sim.constants import ACTUATED, BASE_DIMS, HAND_ACTION_DIMS, HANDS

#: The reference scales the base wrench by its sim dt (1/60 s).
DT_REFERENCE = 1.0 / 60.0

#: Columns of one hand's 26 action dims.
FORCE = slice(0, 3)
TORQUE = slice(3, BASE_DIMS)
JOINTS = slice(BASE_DIMS, HAND_ACTION_DIMS)


def force_scale(transition_scale: float) -> float:
    """Base force in N per unit action (the reference's ``dt x transition_scale x 1e5``)."""
    return DT_REFERENCE * transition_scale * 1e5


def torque_scale(orientation_scale: float) -> float:
    """Base torque in N m per unit action (the reference's ``dt x orientation_scale x 1e3``)."""
    return DT_REFERENCE * orientation_scale * 1e3


def joint_columns() -> list[int]:
    """The 40 columns of the 52-d action that hold joint targets: the right hand's 20, then the left hand's."""
    return [h * HAND_ACTION_DIMS + JOINTS.start + i for h in range(len(HANDS)) for i in range(len(ACTUATED))]


def ctrl_mid_half(lo: Any, hi: Any) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half-width (float64) of ctrl ranges ``[lo, hi]``, the constants of `unit_to_ctrl`."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    return (lo + hi) / 2, (hi - lo) / 2


def unit_to_ctrl(u: Any, mid: Any, half: Any) -> Any:
    """Units ``u`` -> ctrl values ``mid + half x u`` (see `ctrl_mid_half`); numpy arrays or torch tensors."""
    return mid + half * u


def ctrl_to_unit(x: Any, lo: Any, hi: Any) -> np.ndarray:
    """The inverse of `unit_to_ctrl`, clipped to [-1, 1]: ``2 (x - lo) / (hi - lo) - 1``."""
    return np.clip(2.0 * (np.asarray(x, float) - lo) / (hi - lo) - 1.0, -1.0, 1.0)
