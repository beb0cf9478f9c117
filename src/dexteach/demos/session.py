"""The live recording session around the `Recorder`: keys, a success prompt and an optional MuJoCo viewer.

Keys on a terminal (cbreak mode): ``s`` start, ``e`` stop, ``d`` discard, ``n`` next subtask, ``q`` quit;
without a TTY episodes start at once, with no keys and no prompt. Saving (``save_demos`` with task, config,
retargeter and git commit in the metadata) is the CLI's job.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

from dexteach.demos.episode import Episode
from dexteach.demos.record import Recorder, StepResult, record_episode, sampler_frames
from dexteach.demos.retarget import Retargeter

if TYPE_CHECKING:
    from dexteach.tasks.base import BimanualTask

KEYS = {"s": "start", "e": "stop", "d": "discard", "n": "next", "q": "quit"}
HELP = "keys: [s] start  [e] stop  [d] discard  [n] next subtask  [q] quit"


class KeyReader:
    """Non-blocking single-key reader on a TTY (cbreak mode); ``enabled`` is False when stdin is no TTY."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stdin
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)()) and os.name == "posix"
        self._old = None

    def __enter__(self) -> KeyReader:
        if self.enabled:
            import termios
            import tty

            fd = self.stream.fileno()
            self._old = termios.tcgetattr(fd)
            tty.setcbreak(fd)
        return self

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            import termios

            termios.tcsetattr(self.stream.fileno(), termios.TCSADRAIN, self._old)
            self._old = None

    def poll(self) -> str | None:
        """The command of a pressed key (see `KEYS`), or None."""
        if not self.enabled:
            return None
        import select

        ready, _, _ = select.select([self.stream], [], [], 0)
        return KEYS.get(self.stream.read(1).lower()) if ready else None

    def wait(self) -> str:
        """Block until a command key is pressed."""
        while True:
            cmd = self.poll()
            if cmd is not None:
                return cmd
            time.sleep(0.02)


def ask_success(default: bool, keys: KeyReader) -> bool:
    """The y/n success prompt after an episode (default from the task's success; no TTY = the default)."""
    if not keys.enabled:
        return default
    print(f"success? [{'Y/n' if default else 'y/N'}] ", end="", flush=True)
    while True:
        ch = keys.stream.read(1).lower()
        if ch in ("y", "n", "\n", "\r"):
            print(ch if ch in "yn" else "")
            return default if ch in ("\n", "\r") else ch == "y"


class _Viewer:
    """Optional live MuJoCo viewer mirroring env 0 (only with a display; never in tests)."""

    def __init__(self, task: BimanualTask, enabled: bool):
        self.handle = None
        if not enabled or not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            return
        try:
            import mujoco
            import mujoco.viewer

            self.task, self.data = task, mujoco.MjData(task.model)
            self.handle = mujoco.viewer.launch_passive(task.model, self.data)
        except Exception as exc:  # no GL / viewer: record without it
            print(f"viewer unavailable: {exc}", file=sys.stderr)
            self.handle = None

    def sync(self) -> None:
        if self.handle is None or not self.handle.is_running():
            return
        import mujoco

        self.data.qpos[:] = self.task.backend.field("qpos")[0].numpy()
        mujoco.mj_forward(self.task.model, self.data)
        self.handle.sync()

    def close(self) -> None:
        if self.handle is not None:
            self.handle.close()


@dataclass
class SessionConfig:
    """Settings of a live recording session."""

    episodes: int = 1
    max_steps: int | None = None
    viewer: bool = True
    realtime: bool = True
    keep_failed: bool = True
    hold_steps: int = 15  # with a subtask: steps recorded after its predicate first holds


def record_session(task: BimanualTask, sampler, retargeter: Retargeter, session: SessionConfig, teacher: str = "",
                   log=print, on_episode: Callable[[Episode], None] | None = None,
                   start_states: list | None = None, subtask: int | None = None) -> list[Episode]:
    """Record up to ``session.episodes`` episodes from a live sampler with keys, prompt and viewer.

    ``on_episode`` runs on every kept episode as soon as it is finished (the CLI saves the file there, so Ctrl-C
    loses no finished episode). ``start_states``: episode k starts from state k mod n (`StartState`s);
    ``subtask``: record only that subtask (labels, and the end ``session.hold_steps`` steps after its predicate).
    """
    rec = Recorder(task, retargeter, max_steps=session.max_steps)
    frames = sampler_frames(sampler)
    episodes: list[Episode] = []
    viewer = _Viewer(task, session.viewer)
    with KeyReader() as keys:
        log(HELP if keys.enabled else "stdin is not a TTY: episodes start at once, no keys, no prompt")
        try:
            while len(episodes) < session.episodes:
                if keys.enabled:
                    log(f"episode {len(episodes) + 1}/{session.episodes}: press [s] to start")
                    cmd = keys.wait()
                    if cmd == "quit":
                        break
                    if cmd != "start":
                        continue
                quit_now = False

                def on_step(r: Recorder, res: StepResult) -> str | None:
                    nonlocal quit_now
                    viewer.sync()
                    cmd = keys.poll()
                    if cmd == "quit":
                        quit_now = True
                        return "stop"
                    return cmd if cmd in ("stop", "discard", "next") else None

                start = start_states[len(episodes) % len(start_states)] if start_states else None
                ep = record_episode(rec, frames, seed=task.noise_seed, teacher=teacher, source=sampler.source.name,
                                    realtime=session.realtime, max_steps=session.max_steps, on_step=on_step,
                                    start_state=start, subtask=subtask,
                                    hold_steps=session.hold_steps if subtask is not None else None)
                if ep is not None and start is not None:
                    ep.extra["start_state"] = start.label
                if ep is None:
                    log("episode discarded")
                else:
                    ep.succeeded = ask_success(ep.succeeded, keys)
                    if ep.succeeded or session.keep_failed:
                        episodes.append(ep)
                        if on_episode is not None:
                            on_episode(ep)
                    log(f"episode {len(episodes)}: {ep.num_steps} steps, return {ep.rewards.sum():.1f}, "
                        f"success {ep.succeeded}, tracking lost {ep.extra['lost_steps']} steps")
                if quit_now:
                    break
        finally:
            viewer.close()
    return episodes


def session_metadata(session: SessionConfig) -> dict:
    """The session settings for the dataset config."""
    return asdict(session)


