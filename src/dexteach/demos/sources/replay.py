"""Replay recorded hand frames (npz recording or a demo file's raw tracking) as a live source.

npz layout: ``hand_joints`` (T, 2, 26, 3) m, ``valid`` (T, 2, 26) bool, ``palm`` (T, 2, 7), ``t`` (T,) s. A demo
HDF5 (`save_demos`) is read from one episode's ``infos``. Playback follows the recorded timestamps on the
source's clock, so a re-retargeting run sees the frames at the rate they were recorded.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from dexteach.demos.hand import HandFrame, arrays_to_frames, frames_to_arrays
from dexteach.demos.sources.base import ThreadedSource
from dexteach.errors import DexteachError


def save_npz(path: str | Path, frames: Sequence[HandFrame]) -> Path:
    """Write frames as a replay npz recording."""
    a = frames_to_arrays(frames)
    np.savez_compressed(path, hand_joints=a["hand_joints"], valid=a["hand_valid"], palm=a["palm"], t=a["t"])
    return Path(path)


def load_frames(path: str | Path, episode: int = 0) -> list[HandFrame]:
    """Frames from an npz recording or from episode ``episode`` of a demo HDF5 file."""
    path = Path(path)
    if not path.is_file():
        raise DexteachError(f"replay file not found: {path}")
    if path.suffix == ".npz":
        try:
            with np.load(path) as z:
                return arrays_to_frames(z["hand_joints"], z["valid"], z["palm"], z["t"], source="replay")
        except (KeyError, ValueError, OSError) as exc:
            raise DexteachError(f"{path} is not a hand recording (needs hand_joints, valid, palm, t): {exc}") from None
    from dexteach.demos.dataset import load_demos

    ds = load_demos(path)
    if not 0 <= episode < ds.num_episodes:
        raise DexteachError(f"{path} has {ds.num_episodes} episodes; episode {episode} does not exist")
    ep = ds.episodes[episode]
    return arrays_to_frames(ep.hand_joints, ep.hand_valid, ep.palm, ep.timestamps, source="replay")


class ReplaySource(ThreadedSource):
    """Plays stored frames back in real time (``loop`` to restart at the end, else the last frame stays)."""

    name = "replay"

    def __init__(self, frames: Sequence[HandFrame] | str | Path, episode: int = 0, loop: bool = False,
                 rate_hz: float | None = None, clock: Callable[[], float] = time.monotonic):
        self.frames = list(frames) if isinstance(frames, Sequence) and not isinstance(frames, str) \
            else load_frames(frames, episode)
        if not self.frames:
            raise DexteachError("replay source has no frames")
        t = np.array([f.timestamp for f in self.frames])
        self._t = t - t[0]
        if rate_hz is None:
            dt = np.median(np.diff(t)) if len(t) > 1 else 1.0 / 60.0
            rate_hz = 1.0 / dt if dt > 0 else 60.0
        super().__init__(rate_hz, clock)
        self.loop = loop
        self._t0: float | None = None

    def __len__(self) -> int:
        return len(self.frames)

    def index_at(self, elapsed: float) -> int:
        """Index of the stored frame shown ``elapsed`` s after start."""
        if self.loop and len(self._t) > 1:
            period = self._t[-1] + (self._t[1] - self._t[0])
            elapsed = elapsed % period
        return int(np.clip(np.searchsorted(self._t, elapsed, side="right") - 1, 0, len(self.frames) - 1))

    def open(self) -> None:
        """Start the playback clock."""
        self._t0 = self.clock()

    def poll(self) -> HandFrame:
        """The stored frame for the current time, stamped with the receive time."""
        now = self.clock()
        frame = self.frames[self.index_at(now - (self._t0 if self._t0 is not None else now))]
        return replace(frame, timestamp=now)
