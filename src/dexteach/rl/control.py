"""The teacher's control channel: commands a second terminal (or a later browser console) sends to a run.

A command is a small JSON file ``{"cmd": ..., "arg": ...}`` in ``RUN_DIR/commands/``, written atomically (a
dot-file in the same folder, then ``os.replace``) so the trainer never reads half a file. The trainer polls
the folder once per iteration (and every ``poll_seconds`` while paused or waiting for demos), applies the
files in name order (names start with a nanosecond timestamp) and deletes each one it applied. In-process
callers use `CommandInbox.put` instead; both routes end in the same queue.
"""

from __future__ import annotations

import json
import os
import queue
import time
from pathlib import Path

from dexteach.errors import DexteachError, check_choice

COMMAND_NAMES = ("replay", "next-subtask", "pause", "resume", "add-demos", "continue")
COMMANDS_DIR = "commands"


def _check(cmd: str, arg: str | None) -> None:
    check_choice("teach command", cmd, COMMAND_NAMES)
    if cmd == "add-demos" and not arg:
        raise DexteachError("add-demos needs a PATH to a demo file")


def send_command(run_dir: str | Path, cmd: str, arg: str | None = None) -> Path:
    """Drop command `cmd` (with optional `arg`) into RUN_DIR/commands atomically; returns the file written."""
    _check(cmd, arg)
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise DexteachError(f"run dir not found: {run_dir}")
    if cmd == "add-demos":
        arg = str(Path(arg).resolve())  # the trainer may run in another working directory
    folder = run_dir / COMMANDS_DIR
    folder.mkdir(exist_ok=True)
    name = f"{time.time_ns():020d}-{os.getpid()}.json"
    tmp = folder / f".{name}.tmp"
    tmp.write_text(json.dumps({"cmd": cmd, "arg": arg}))
    os.replace(tmp, folder / name)
    return folder / name


class CommandInbox:
    """Collects commands from the in-process queue and, when a run dir is given, from RUN_DIR/commands."""

    def __init__(self, run_dir: str | Path | None = None):
        self.folder = None if run_dir is None else Path(run_dir) / COMMANDS_DIR
        self._queue: queue.Queue[tuple[str, str | None]] = queue.Queue()

    def put(self, cmd: str, arg: str | None = None) -> None:
        """Queue a command in process (thread-safe)."""
        _check(cmd, arg)
        self._queue.put((cmd, arg))

    def poll(self) -> list[tuple[str, str | None]]:
        """All pending commands, oldest first; files are deleted once read. Bad files are skipped."""
        out: list[tuple[str, str | None]] = []
        while not self._queue.empty():
            out.append(self._queue.get_nowait())
        if self.folder is not None and self.folder.is_dir():
            for path in sorted(self.folder.glob("[0-9]*.json")):
                try:
                    msg = json.loads(path.read_text())
                    cmd, arg = str(msg["cmd"]), msg.get("arg")
                    _check(cmd, arg)
                    out.append((cmd, arg))
                except (OSError, ValueError, KeyError, TypeError, DexteachError):
                    pass
                path.unlink(missing_ok=True)
        return out
