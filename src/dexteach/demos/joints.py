"""The 20 actuated Shadow-hand joints (OpenAI naming, J0 distal) and the per-hand action layout.

Names, order and ranges are those of the actuators in Gymnasium-Robotics' ``hand/shared.xml``
(``robot0:A_WRJ1`` ... ``robot0:A_THJ0``). The coupled distal joints FFJ0/MFJ0/RFJ0/LFJ0 have no actuator: the
sim's tendons make them follow J1, so retargeters output J1 only.

Per hand the action is 26-d: [0:3] base force, [3:6] base torque, [6:26] joint targets in [-1, 1] mapped
linearly onto the ranges below; the right hand comes first (52-d in total).
"""

from __future__ import annotations

import numpy as np

from dexteach.errors import DexteachError

SIM_JOINTS: tuple[str, ...] = (
    "WRJ1", "WRJ0",
    "FFJ3", "FFJ2", "FFJ1",
    "MFJ3", "MFJ2", "MFJ1",
    "RFJ3", "RFJ2", "RFJ1",
    "LFJ4", "LFJ3", "LFJ2", "LFJ1",
    "THJ4", "THJ3", "THJ2", "THJ1", "THJ0",
)  # fmt: skip
JOINT_INDEX = {n: i for i, n in enumerate(SIM_JOINTS)}

_RANGES = {
    "WRJ1": (-0.489, 0.14), "WRJ0": (-0.698, 0.489),
    "FFJ3": (-0.349, 0.349), "FFJ2": (0.0, 1.571), "FFJ1": (0.0, 1.571),
    "MFJ3": (-0.349, 0.349), "MFJ2": (0.0, 1.571), "MFJ1": (0.0, 1.571),
    "RFJ3": (-0.349, 0.349), "RFJ2": (0.0, 1.571), "RFJ1": (0.0, 1.571),
    "LFJ4": (0.0, 0.785), "LFJ3": (-0.349, 0.349), "LFJ2": (0.0, 1.571), "LFJ1": (0.0, 1.571),
    "THJ4": (-1.047, 1.047), "THJ3": (0.0, 1.222), "THJ2": (-0.209, 0.209), "THJ1": (-0.524, 0.524),
    "THJ0": (-1.571, 0.0),
}  # fmt: skip
JOINT_RANGES = np.array([_RANGES[n] for n in SIM_JOINTS])  # (20, 2) radians, [lower, upper]

BASE_DIMS = 6
HAND_ACTION_DIM = BASE_DIMS + len(SIM_JOINTS)  # 26
ACTION_DIM = 2 * HAND_ACTION_DIM  # 52


def targets_to_unit(targets: np.ndarray) -> np.ndarray:
    """Joint targets in radians (..., 20) -> action values in [-1, 1] (linear map of each range, clipped)."""
    lo, hi = JOINT_RANGES[:, 0], JOINT_RANGES[:, 1]
    return np.clip(2.0 * (np.asarray(targets, float) - lo) / (hi - lo) - 1.0, -1.0, 1.0)


def unit_to_targets(u: np.ndarray) -> np.ndarray:
    """Inverse of `targets_to_unit`: [-1, 1] (..., 20) -> radians."""
    lo, hi = JOINT_RANGES[:, 0], JOINT_RANGES[:, 1]
    return lo + (np.clip(np.asarray(u, float), -1.0, 1.0) + 1.0) * 0.5 * (hi - lo)


def compose_action(base: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Per-hand base commands (..., 2, 6) in [-1, 1] + joint targets (..., 2, 20) rad -> actions (..., 52)."""
    base, targets = np.asarray(base, float), np.asarray(targets, float)
    if base.shape[-2:] != (2, BASE_DIMS) or targets.shape[-2:] != (2, len(SIM_JOINTS)):
        raise DexteachError(f"compose_action needs (...,2,6) and (...,2,20), got {base.shape} and {targets.shape}")
    per_hand = np.concatenate([np.clip(base, -1.0, 1.0), targets_to_unit(targets)], axis=-1)
    return per_hand.reshape(*per_hand.shape[:-2], ACTION_DIM)
