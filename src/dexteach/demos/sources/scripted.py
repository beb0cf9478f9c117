"""A source driven by a function of time, for tests and synthetic teachers; plus a default open/close motion."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from dexteach.demos.hand import NUM_JOINTS, HandFrame, HandPose
from dexteach.demos.joints import JOINT_INDEX, SIM_JOINTS
from dexteach.demos.skeleton import build_skeleton
from dexteach.demos.sources.base import ThreadedSource


def open_close(t: float, period_s: float = 2.0, palm_right=(0.3, -0.15, 0.2), palm_left=(0.3, 0.15, 0.2)) -> HandFrame:
    """Both hands slowly closing and opening all fingers (a cosine with ``period_s``), palms down."""
    c = 0.5 - 0.5 * np.cos(2 * np.pi * t / period_s)
    a = np.zeros(len(SIM_JOINTS))
    for pre in ("FF", "MF", "RF", "LF"):
        a[JOINT_INDEX[f"{pre}J2"]] = 1.2 * c
        a[JOINT_INDEX[f"{pre}J1"]] = 1.0 * c
    a[JOINT_INDEX["THJ1"]], a[JOINT_INDEX["THJ0"]] = -0.3 * c, -0.6 * c
    poses = {}
    for side, pos in (("right", palm_right), ("left", palm_left)):
        joints, palm = build_skeleton(a, side, palm_pos=pos)
        poses[side] = HandPose(side, joints, np.ones(NUM_JOINTS, bool), palm, timestamp=t)
    return HandFrame(t, poses["right"], poses["left"], "scripted")


class ScriptedSource(ThreadedSource):
    """Calls ``fn(t)`` (t = seconds since start) at ``rate_hz``; ``fn`` may return None (tracking lost)."""

    name = "scripted"

    def __init__(self, fn: Callable[[float], HandFrame | None] = open_close, rate_hz: float = 100.0,
                 clock: Callable[[], float] = time.monotonic):
        super().__init__(rate_hz, clock)
        self.fn = fn
        self._t0 = 0.0

    def open(self) -> None:
        """Start the script clock."""
        self._t0 = self.clock()

    def poll(self) -> HandFrame | None:
        """``fn`` at the current script time, stamped with the receive time (None passes through)."""
        now = self.clock()
        frame = self.fn(now - self._t0)
        if frame is not None:
            frame.timestamp = now
        return frame
