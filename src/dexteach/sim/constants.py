"""Names of the Shadow-hand parts the rig and the tasks use, for both hands.

Everything is addressed by name and resolved to ids once per compiled model. The two hands are the same
OpenAI/gymnasium-robotics right-hand model attached twice, with the prefixes below (as Bi-DexHands does).
"""

from __future__ import annotations

HANDS: tuple[str, ...] = ("right", "left")
PREFIX: dict[str, str] = {"right": "rh/", "left": "lh/"}
SOURCE_PREFIX = "robot0:"

#: The 24 hinge joints of one hand in kinematic-tree order (OpenAI naming: J0 is the distal joint).
JOINTS: tuple[str, ...] = (
    "WRJ1", "WRJ0",
    "FFJ3", "FFJ2", "FFJ1", "FFJ0",
    "MFJ3", "MFJ2", "MFJ1", "MFJ0",
    "RFJ3", "RFJ2", "RFJ1", "RFJ0",
    "LFJ4", "LFJ3", "LFJ2", "LFJ1", "LFJ0",
    "THJ4", "THJ3", "THJ2", "THJ1", "THJ0",
)  # fmt: skip

#: The 20 actuated joints, in the order of action dims [6:26] of each hand (the model's actuator order).
ACTUATED: tuple[str, ...] = (
    "WRJ1", "WRJ0",
    "FFJ3", "FFJ2", "FFJ1",
    "MFJ3", "MFJ2", "MFJ1",
    "RFJ3", "RFJ2", "RFJ1",
    "LFJ4", "LFJ3", "LFJ2", "LFJ1",
    "THJ4", "THJ3", "THJ2", "THJ1", "THJ0",
)  # fmt: skip

FINGERS: tuple[str, ...] = ("ff", "mf", "rf", "lf", "th")

#: Per hand: 6 base (force xyz, torque xyz) + 20 joint targets.
BASE_DIMS = 6
HAND_ACTION_DIMS = BASE_DIMS + len(ACTUATED)
ACTION_DIM = 2 * HAND_ACTION_DIMS

#: Reference points (Bi-DexHands): fingertip = distal body origin + 0.02 m along its local z;
#: hand centre = palm origin + 0.08 m local z - 0.02 m local y.
FINGERTIP_OFFSET = (0.0, 0.0, 0.02)
HAND_CENTER_OFFSET = (0.0, -0.02, 0.08)


def name(hand: str, part: str) -> str:
    """Full name of a part of one hand in the composed scene, e.g. ``name("left", "FFJ3") == "lh/robot0:FFJ3"``."""
    return PREFIX[hand] + SOURCE_PREFIX + part
