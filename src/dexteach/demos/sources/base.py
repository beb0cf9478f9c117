"""The hand-tracking source interface and the 60 Hz sampler that turns a live stream into recorder frames.

A `HandSource` produces `HandFrame` s at its own rate in its own thread; ``latest()`` returns the newest one
(or None). The recorder never waits on a device: it calls `Sampler.sample` once per control step (60 Hz), which
holds the last pose of a hand when tracking is lost or the stream stalls, flagging it ``stale`` with all joints
invalid. A lost hand is therefore never read as a zero pose.
"""

from __future__ import annotations

import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable

from dexteach.demos.hand import SIDES, HandFrame, HandPose


class HandSource(ABC):
    """A hand-tracking stream: ``start()``, ``stop()``, ``latest()``; ``name`` and ``rate_hz`` describe it."""

    name: str = "source"
    rate_hz: float = 60.0

    @abstractmethod
    def start(self) -> None:
        """Open the device and begin producing frames (idempotent)."""

    @abstractmethod
    def stop(self) -> None:
        """Stop producing frames and release the device (idempotent)."""

    @abstractmethod
    def latest(self) -> HandFrame | None:
        """The newest frame, or None before the first one."""

    def __enter__(self) -> HandSource:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


class ThreadedSource(HandSource):
    """Base for polling sources: a daemon thread calls `poll` every ``1 / rate_hz`` s and stores its frame."""

    def __init__(self, rate_hz: float, clock: Callable[[], float] = time.monotonic):
        self.rate_hz = float(rate_hz)
        self.clock = clock
        self._lock = threading.Lock()
        self._latest: HandFrame | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None  # an exception raised in the thread, kept for the caller

    @abstractmethod
    def poll(self) -> HandFrame | None:
        """Produce the next frame (None = nothing new); runs in the source thread."""

    def open(self) -> None:
        """Acquire the device (runs in the caller's thread, before the thread starts)."""

    def close(self) -> None:
        """Release the device (after the thread ended)."""

    def publish(self, frame: HandFrame | None) -> None:
        """Store ``frame`` as the latest one (thread-safe)."""
        if frame is not None:
            with self._lock:
                self._latest = frame

    def start(self) -> None:
        """Open the device and start the polling thread."""
        if self._thread is not None:
            return
        self.open()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"dexteach-{self.name}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        try:
            while not self._stop.is_set():
                self.publish(self.poll())
                self._stop.wait(period)
        except BaseException as exc:  # surface device errors to the caller instead of dying silently
            self.error = exc

    def stop(self) -> None:
        """Stop the thread and release the device."""
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._thread = None
        self.close()

    def latest(self) -> HandFrame | None:
        """The newest published frame."""
        with self._lock:
            return self._latest


class Sampler:
    """Zero-order hold of a source at the control rate, with tracking-loss and stall detection.

    Per hand: a fresh pose (present, and its frame newer than ``stale_after_s``) is passed through and
    remembered; otherwise the remembered pose is returned via `HandPose.held` (``stale=True``, valid all False);
    a hand never seen stays None. ``stale_count`` counts held samples per side.
    """

    def __init__(self, source: HandSource, rate_hz: float = 60.0, stale_after_s: float = 0.05,
                 clock: Callable[[], float] | None = None):
        self.source = source
        self.rate_hz = rate_hz
        self.stale_after_s = stale_after_s
        self.clock = clock or getattr(source, "clock", time.monotonic)
        self._last: dict[str, HandPose | None] = {s: None for s in SIDES}
        self.stale_count = {s: 0 for s in SIDES}

    def sample(self) -> HandFrame:
        """The frame to use at this control step (see the class docstring)."""
        now = self.clock()
        frame = self.source.latest()
        fresh_frame = frame is not None and now - frame.timestamp <= self.stale_after_s
        out = {}
        for side in SIDES:
            pose = frame.hand(side) if fresh_frame else None
            if pose is not None and not pose.stale and pose.valid.any():
                self._last[side] = pose
                out[side] = pose
            elif self._last[side] is not None:
                self.stale_count[side] += 1
                out[side] = self._last[side].held()
            else:
                out[side] = None
        return HandFrame(now, out["right"], out["left"], self.source.name)
