"""The 20 actuated Shadow-hand joints (OpenAI naming, J0 distal) and the per-hand action layout.

Names and order come from `dexteach.sim.constants`; the ranges are read from the actuators of the installed
Gymnasium-Robotics hand model (``robot0:A_WRJ1`` ... ``robot0:A_THJ0``). The coupled distal joints
FFJ0/MFJ0/RFJ0/LFJ0 have no actuator: the sim's tendons make them follow J1, so retargeters output J1 only.

The 52-d action's layout and its unit <-> range map are `dexteach.sim.actions` (per hand, right first: base
force, base torque, 20 joint targets in [-1, 1] mapped linearly onto the ranges below).
"""

from __future__ import annotations

import functools

import numpy as np

from dexteach.errors import DexteachError
from dexteach.sim import actions as A
from dexteach.sim.constants import ACTION_DIM, ACTUATED, BASE_DIMS, SOURCE_PREFIX

SIM_JOINTS: tuple[str, ...] = ACTUATED
JOINT_INDEX = {n: i for i, n in enumerate(SIM_JOINTS)}


@functools.cache
def _joint_ranges() -> np.ndarray:
    """(20, 2) [lower, upper] in radians, read from the installed hand model's actuators."""
    from dexteach.sim.assets import load_hand_spec

    m = load_hand_spec().compile()
    return np.array([m.actuator(f"{SOURCE_PREFIX}A_{n}").ctrlrange for n in SIM_JOINTS], dtype=float)


def __getattr__(name: str) -> np.ndarray:
    # JOINT_RANGES is read lazily so that importing dexteach.demos does not load MuJoCo
    if name == "JOINT_RANGES":
        return _joint_ranges()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def targets_to_unit(targets: np.ndarray) -> np.ndarray:
    """Joint targets in radians (..., 20) -> action values in [-1, 1] (linear map of each range, clipped)."""
    return A.ctrl_to_unit(targets, _joint_ranges()[:, 0], _joint_ranges()[:, 1])


def unit_to_targets(u: np.ndarray) -> np.ndarray:
    """Inverse of `targets_to_unit`: [-1, 1] (..., 20) -> radians."""
    mid, half = A.ctrl_mid_half(_joint_ranges()[:, 0], _joint_ranges()[:, 1])
    return A.unit_to_ctrl(np.clip(np.asarray(u, float), -1.0, 1.0), mid, half)


def compose_action(base: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Per-hand base commands (..., 2, 6) in [-1, 1] + joint targets (..., 2, 20) rad -> actions (..., 52)."""
    base, targets = np.asarray(base, float), np.asarray(targets, float)
    if base.shape[-2:] != (2, BASE_DIMS) or targets.shape[-2:] != (2, len(SIM_JOINTS)):
        raise DexteachError(f"compose_action needs (...,2,6) and (...,2,20), got {base.shape} and {targets.shape}")
    per_hand = np.concatenate([np.clip(base, -1.0, 1.0), targets_to_unit(targets)], axis=-1)
    return per_hand.reshape(*per_hand.shape[:-2], ACTION_DIM)
