"""Ultraleap / Leap Motion source via the LeapC Python bindings (package ``leap``, not on PyPI).

Install (needs the Ultraleap Hand Tracking service, Gemini 5.x): clone
https://github.com/ultraleap/leapc-python-bindings, then ``pip install -e leapc-python-api`` (build
``leapc-cffi`` with a C compiler if your Python is not the one the SDK ships a module for).

Bone -> OpenXR mapping (per digit): metacarpal.prev -> *_METACARPAL, metacarpal.next -> *_PROXIMAL,
proximal.next -> *_INTERMEDIATE, intermediate.next -> *_DISTAL, distal.next -> *_TIP. The thumb's metacarpal has
zero length, so for the thumb: proximal.prev -> THUMB_METACARPAL, proximal.next -> THUMB_PROXIMAL,
intermediate.next -> THUMB_DISTAL, distal.next -> THUMB_TIP. WRIST = arm.next_joint, PALM = palm.position.
Palm orientation is rebuilt from palm.normal / palm.direction (OpenXR basis X = normal x direction,
Y = -normal, Z = -direction). Units mm -> m; the device frame (desktop mode: +x right, +y up, +z toward the
user) is rotated into ours (+x away from the user, +y left, +z up), then ``device_pos`` is added.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from dexteach.demos.hand import NUM_JOINTS, HandFrame, HandPose, J
from dexteach.demos.quat import matrix_to_quat, normalize
from dexteach.demos.sources.base import HandSource
from dexteach.errors import DexteachError

# our frame <- Leap desktop frame
LEAP_TO_OURS = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
_DIGITS = ("THUMB", "INDEX", "MIDDLE", "RING", "LITTLE")
INSTALL_HINT = ("LeapSource needs the Ultraleap LeapC Python bindings ('leap'), which are not on PyPI: install the "
                "Ultraleap Hand Tracking service, clone github.com/ultraleap/leapc-python-bindings and run "
                "'pip install -e leapc-python-api' in your venv")


def _v(x) -> np.ndarray:
    return np.array([x.x, x.y, x.z], dtype=float)


def leap_hand_to_pose(hand, timestamp: float, rot: np.ndarray = LEAP_TO_OURS, device_pos=(0.0, 0.0, 0.0)) -> HandPose:
    """One LeapC ``Hand`` (attribute access only) -> `HandPose` in our frame (metres)."""
    pts = np.zeros((NUM_JOINTS, 3))
    for name, digit in zip(_DIGITS, hand.digits, strict=True):
        if name == "THUMB":
            chain = (digit.proximal.prev_joint, digit.proximal.next_joint, digit.intermediate.next_joint,
                     digit.distal.next_joint)
            first = J["THUMB_METACARPAL"]
        else:
            chain = (digit.metacarpal.prev_joint, digit.metacarpal.next_joint, digit.proximal.next_joint,
                     digit.intermediate.next_joint, digit.distal.next_joint)
            first = J[f"{name}_METACARPAL"]
        for k, p in enumerate(chain):
            pts[first + k] = _v(p)
    pts[J["WRIST"]] = _v(hand.arm.next_joint)
    pts[J["PALM"]] = _v(hand.palm.position)
    pts = pts * 1e-3 @ rot.T + np.asarray(device_pos, float)
    n = normalize(rot @ _v(hand.palm.normal))
    d = normalize(rot @ _v(hand.palm.direction))
    d = normalize(d - (d @ n) * n)
    basis = np.stack([np.cross(n, d), -n, -d], axis=1)  # columns = OpenXR X, Y, Z
    palm = np.concatenate([pts[J["PALM"]], matrix_to_quat(basis)])
    side = "left" if "left" in str(getattr(hand, "type", "")).lower() else "right"
    conf = float(getattr(hand, "confidence", 1.0))
    return HandPose(side, pts, np.ones(NUM_JOINTS, bool), palm, timestamp=timestamp, confidence=conf)


class LeapSource(HandSource):
    """Frames from the Ultraleap service, pushed by a LeapC listener thread (~90-120 Hz)."""

    name = "leap"

    def __init__(self, device_pos=(0.0, 0.0, 0.0), rate_hz: float = 100.0, clock: Callable[[], float] = time.monotonic):
        try:
            import leap  # noqa: F401
        except ImportError:
            raise DexteachError(INSTALL_HINT) from None
        self.rate_hz = rate_hz
        self.clock = clock
        self.device_pos = np.asarray(device_pos, float)
        self._latest: HandFrame | None = None
        self._conn = None
        self._ctx = None

    def _on_hands(self, hands, device_time: float) -> None:
        poses = {}
        for hand in hands:
            pose = leap_hand_to_pose(hand, device_time, device_pos=self.device_pos)
            poses[pose.side] = pose
        self._latest = HandFrame(self.clock(), poses.get("right"), poses.get("left"), self.name)  # atomic swap

    def start(self) -> None:
        """Connect to the tracking service and register the listener."""
        if self._conn is not None:
            return
        import leap

        source = self

        class _Listener(leap.Listener):
            def on_tracking_event(self, event):
                source._on_hands(event.hands, event.timestamp * 1e-6)

        self._conn = leap.Connection()
        self._conn.add_listener(_Listener())
        self._ctx = self._conn.open()
        self._ctx.__enter__()
        self._conn.set_tracking_mode(leap.TrackingMode.Desktop)

    def stop(self) -> None:
        """Close the connection."""
        if self._ctx is not None:
            self._ctx.__exit__(None, None, None)
        self._conn = self._ctx = None

    def latest(self) -> HandFrame | None:
        """The newest frame from the listener."""
        return self._latest
