"""Hand-tracking frames in the OpenXR ``XR_EXT_hand_tracking`` 26-joint layout, for both hands.

Every tracking source (Leap, MediaPipe, replay, scripted) converts its device data into this one type, so the
retargeters and the recorder never see device specifics. Units are metres in *our tracking frame*:
right-handed, +x forward (away from the teacher), +y to the teacher's left, +z up.

Palm orientation (quaternion ``wxyz``) follows the OpenXR palm-joint convention: local +Y is the back of the hand
(dorsal), local -Z points along the fingers (distal), local +X = Y x Z. A missing hand is stored as NaN positions
with all validity flags False, never as a zero pose.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from dexteach.errors import DexteachError

_FINGERS = ("INDEX", "MIDDLE", "RING", "LITTLE")
OPENXR_JOINTS: tuple[str, ...] = (
    "PALM",
    "WRIST",
    "THUMB_METACARPAL",
    "THUMB_PROXIMAL",
    "THUMB_DISTAL",
    "THUMB_TIP",
    *(f"{f}_{b}" for f in _FINGERS for b in ("METACARPAL", "PROXIMAL", "INTERMEDIATE", "DISTAL", "TIP")),
)
NUM_JOINTS = 26
J = {name: i for i, name in enumerate(OPENXR_JOINTS)}  # name -> index
SIDES = ("right", "left")  # storage order: right hand first, as in the action layout


@dataclass
class HandPose:
    """One hand: ``joints`` (26, 3) m, ``valid`` (26,) bool, ``palm`` (7,) = pos (3) + quat wxyz (4).

    ``timestamp`` is the device time of the measurement (s); ``stale`` is True when the pose is a held copy of
    an older one (tracking lost or the stream stalled), in which case ``valid`` is all False as well.
    """

    side: str
    joints: np.ndarray
    valid: np.ndarray
    palm: np.ndarray
    timestamp: float = 0.0
    stale: bool = False
    confidence: float = 1.0

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise DexteachError(f"hand side must be 'right' or 'left', got {self.side!r}")
        self.joints = np.asarray(self.joints, dtype=np.float64).reshape(NUM_JOINTS, 3)
        self.valid = np.asarray(self.valid, dtype=bool).reshape(NUM_JOINTS)
        self.palm = np.asarray(self.palm, dtype=np.float64).reshape(7)

    def held(self) -> HandPose:
        """A stale copy of this pose: same positions, all joints flagged invalid."""
        return replace(self, joints=self.joints.copy(), valid=np.zeros(NUM_JOINTS, bool), palm=self.palm.copy(),
                       stale=True)


@dataclass
class HandFrame:
    """Both hands at one instant; ``timestamp`` is the host receive time (s, the sampler's clock)."""

    timestamp: float
    right: HandPose | None = None
    left: HandPose | None = None
    source: str = field(default="", compare=False)

    def hand(self, side: str) -> HandPose | None:
        """The pose of ``side`` ('right' or 'left')."""
        return self.right if side == "right" else self.left


def frames_to_arrays(frames: Sequence[HandFrame]) -> dict[str, np.ndarray]:
    """Stack frames into storage arrays: hand_joints (T,2,26,3), hand_valid (T,2,26), palm (T,2,7), t (T,).

    Missing hands become NaN positions/palm with valid False.
    """
    n = len(frames)
    joints = np.full((n, 2, NUM_JOINTS, 3), np.nan)
    valid = np.zeros((n, 2, NUM_JOINTS), bool)
    palm = np.full((n, 2, 7), np.nan)
    t = np.zeros(n)
    for i, fr in enumerate(frames):
        t[i] = fr.timestamp
        for h, side in enumerate(SIDES):
            pose = fr.hand(side)
            if pose is not None:
                joints[i, h], valid[i, h], palm[i, h] = pose.joints, pose.valid, pose.palm
    return {"hand_joints": joints, "hand_valid": valid, "palm": palm, "t": t}


def arrays_to_frames(hand_joints: np.ndarray, hand_valid: np.ndarray, palm: np.ndarray,
                     t: np.ndarray | None = None, source: str = "") -> list[HandFrame]:
    """Inverse of `frames_to_arrays`: a hand whose positions are all non-finite becomes None."""
    hand_joints = np.asarray(hand_joints, float)
    hand_valid = np.asarray(hand_valid, bool)
    palm = np.asarray(palm, float)
    n = hand_joints.shape[0]
    if hand_joints.shape[1:] != (2, NUM_JOINTS, 3) or hand_valid.shape != (n, 2, NUM_JOINTS) or palm.shape != (n, 2, 7):
        raise DexteachError(
            f"hand arrays must be (T,2,26,3), (T,2,26), (T,2,7); got {hand_joints.shape}, {hand_valid.shape}, "
            f"{palm.shape}"
        )
    t = np.arange(n) / 60.0 if t is None else np.asarray(t, float)
    frames = []
    for i in range(n):
        poses = {}
        for h, side in enumerate(SIDES):
            if np.isfinite(hand_joints[i, h]).any():
                poses[side] = HandPose(side, hand_joints[i, h], hand_valid[i, h], palm[i, h], float(t[i]),
                                       stale=not hand_valid[i, h].any())
        frames.append(HandFrame(float(t[i]), poses.get("right"), poses.get("left"), source))
    return frames
