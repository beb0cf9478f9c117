"""The run dir: its file names, how its files are read and written, its metrics rows, and whether a trainer is live.

One owner for what ``dexteach train`` leaves in a run dir, so the trainer, ``eval``, ``teach-cmd``, the plots,
the experiment runner and the console all agree on what a run dir is, how a bad file reads and who is live:

- Files: `CONFIG` (the resolved TrainConfig), `RUN` (task, demo paths, the env's resolved task config), `ENV`
  (task and dims, for senders),
  `TRAINER` (state and heartbeat), `METRICS` (one JSON line per iteration), `CHECKPOINT`, `GIT`, `LOCK`, and the
  folders `COMMANDS` (teacher commands), `TB`, `STATES`. `is_run_dir`: one of `MARKERS` is a file.
- Reads: `read_json` is strict (`RunFileError`, one line naming the file, for a missing, binary, torn or
  non-object file); `read_json_or_none` is tolerant (None for all of those), for files a live writer may be
  replacing. Metrics rows: `read_rows`, `rows_since` (from a byte offset, a partly written last line waits)
  and `last_row`; a row is a JSON object with an integer ``iteration``, anything else (a line cut by a kill)
  is skipped, and so are events without an integer iteration.
- Writes: `write_text`, `write_bytes`, `write_json` go through a temporary file in the same folder and
  ``os.replace``, so a reader never sees half a file.
- Liveness: a trainer holds an exclusive ``flock`` on `LOCK` for its whole life (`hold_lock`); the kernel drops
  it when the process dies, however it dies. `live_pid` probes it and `trainer_status` words it. Nothing else
  (pids, heartbeats, metrics ages) decides whether a trainer is live.

Torch-free and quick to import: ``dexteach plot`` and the experiment report read run dirs through it too.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shutil
import time
from pathlib import Path
from typing import Any, NamedTuple

from dexteach.errors import DexteachError

CONFIG, RUN, ENV, TRAINER = "config.json", "run.json", "env.json", "trainer.json"
METRICS, CHECKPOINT, GIT, LOCK = "metrics.jsonl", "checkpoint.pt", "git.txt", "trainer.lock"
COMMANDS, REJECTED, TB, STATES, UPLOADS = "commands", "rejected", "tb", "states", "uploads"
MARKERS = (CONFIG, RUN, METRICS, CHECKPOINT)  # any of these, as a file, makes a folder a run dir
RUN_FILES = (CONFIG, RUN, GIT, METRICS, CHECKPOINT, ENV, TRAINER)  # what `clear_run_dir` removes
RUN_DIRS = (TB, COMMANDS)
TAIL_BYTES = 65536  # `last_row` reads this much from the end of the metrics file


class RunFileError(DexteachError):
    """A run dir's file is missing, unreadable or not what it should be; the message names the file."""


class RunDirBusy(DexteachError):
    """A live trainer holds the run dir (its pid is in the message and in `pid`)."""

    def __init__(self, message: str, pid: int | None):
        super().__init__(message)
        self.pid = pid


def is_int(value: object) -> bool:
    """An int that is not a bool (what a JSON integer field must be)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_run_dir(path: str | Path) -> bool:
    """Whether `path` holds a run: one of config.json, run.json, the metrics file or the checkpoint is a file."""
    return any((Path(path) / name).is_file() for name in MARKERS)


def clear_run_dir(path: str | Path) -> None:
    """Remove a run's own files and folders (only those a run writes; other files and the lock are kept)."""
    path = Path(path)
    for name in RUN_FILES:
        (path / name).unlink(missing_ok=True)
    for name in RUN_DIRS:
        if (path / name).is_dir():
            shutil.rmtree(path / name)


# --- reads ---------------------------------------------------------------------------------------------------
def read_json(path: str | Path) -> dict[str, Any]:
    """A JSON object file, strictly: `RunFileError` naming the file when it is missing, binary, torn or no object."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RunFileError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise RunFileError(f"{path}: not a text file") from None
    except OSError as exc:
        raise RunFileError(f"{path}: unreadable ({exc.strerror or exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RunFileError(f"{path}: invalid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    except RecursionError:
        raise RunFileError(f"{path}: invalid JSON (nested too deeply)") from None
    if not isinstance(data, dict):
        raise RunFileError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def read_json_or_none(path: str | Path) -> dict[str, Any] | None:
    """A JSON object file, tolerantly: None when it is missing or anything `read_json` would refuse."""
    try:
        return read_json(path)
    except RunFileError:
        return None


def _row(line: bytes) -> dict[str, Any] | None:
    """One metrics line as a row, or None (torn, not JSON, not an object, no integer iteration)."""
    try:
        row = json.loads(line)
    except (ValueError, RecursionError):  # a line cut by a kill, bytes that are not text
        return None
    if not isinstance(row, dict) or not is_int(row.get("iteration")):  # every row the trainer writes has one
        return None
    events = row.get("events", [])
    row["events"] = [e for e in events if isinstance(e, dict) and is_int(e.get("iteration"))] \
        if isinstance(events, list) else []
    return row


def parse_rows(data: bytes) -> list[dict[str, Any]]:
    """The rows in a chunk of the metrics file (see `_row` for what is skipped)."""
    return [row for row in map(_row, data.splitlines()) if row is not None]


def metrics_path(run_dir: str | Path) -> Path:
    """RUN_DIR's metrics file."""
    return Path(run_dir) / METRICS


def has_metrics(run_dir: str | Path) -> bool:
    """Whether the run has written its metrics file."""
    return metrics_path(run_dir).is_file()


def read_rows(run_dir: str | Path) -> list[dict[str, Any]]:
    """Every row of the run's metrics file; `RunFileError` when the run has none."""
    path = metrics_path(run_dir)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise RunFileError(f"{run_dir} has no {METRICS} (is it a dexteach train run dir?)") from None
    except OSError as exc:
        raise RunFileError(f"{path}: unreadable ({exc.strerror or exc})") from None
    return parse_rows(data)


class Chunk(NamedTuple):
    """What `rows_since` read: the new rows, the offset to read from next, and whether the file started over."""

    rows: list[dict[str, Any]]
    offset: int
    reset: bool


def rows_since(run_dir: str | Path, offset: int) -> Chunk:
    """Rows appended since byte `offset`, up to the last whole line; from 0 (reset) when the file shrank."""
    path = metrics_path(run_dir)
    try:
        size = path.stat().st_size
    except OSError:
        return Chunk([], offset, False)
    reset = size < offset
    start = 0 if reset else offset
    if size == start:
        return Chunk([], start, reset)
    try:
        with path.open("rb") as f:
            f.seek(start)
            data = f.read(size - start)
    except OSError:
        return Chunk([], offset, False)
    end = data.rfind(b"\n")
    if end < 0:
        return Chunk([], start, reset)
    return Chunk(parse_rows(data[:end]), start + end + 1, reset)


def last_row(run_dir: str | Path) -> dict[str, Any] | None:
    """The last complete iteration row (one with ``env_steps``), read from the end of the file; None without."""
    try:
        with metrics_path(run_dir).open("rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - TAIL_BYTES))
            lines = f.read().splitlines()
    except OSError:
        return None
    for line in reversed(lines):
        row = _row(line)
        if row is not None and "env_steps" in row:
            return row
    return None


def metrics_age(run_dir: str | Path) -> float | None:
    """Seconds since the metrics file last changed (None without one)."""
    try:
        return round(time.time() - metrics_path(run_dir).stat().st_mtime, 1)
    except OSError:
        return None


def truncate_metrics(run_dir: str | Path, offset: int | None, iteration: int) -> None:
    """Cut the metrics file back to a checkpoint at `iteration` (atomic).

    To the checkpoint's byte `offset` when that ends a line; else (an old checkpoint, a file edited since) keep
    the rows whose iteration is at most `iteration`.
    """
    path = metrics_path(run_dir)
    if not path.is_file():
        return
    data = path.read_bytes()
    if offset is not None and 0 <= offset <= len(data) and (offset == 0 or data[offset - 1 : offset] == b"\n"):
        kept = data[:offset]
    else:
        kept = b"".join(line + b"\n" for line in data.splitlines()
                        if (row := _row(line)) is not None and row["iteration"] <= iteration)
    if kept != data:
        write_bytes(path, kept)


# --- writes --------------------------------------------------------------------------------------------------
def tmp_name(path: Path) -> Path:
    """The temporary name an atomic write of `path` uses: ``.NAME.tmp<PID>`` in the same folder."""
    return path.with_name(f".{path.name}.tmp{os.getpid()}")


def write_bytes(path: str | Path, data: bytes) -> None:
    """Write `data` to `path` via a temporary file + ``os.replace`` (a reader sees the old or the new file)."""
    path = Path(path)
    tmp = tmp_name(path)
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> None:
    """`write_bytes` of UTF-8 text."""
    write_bytes(path, text.encode())


def write_json(path: str | Path, data: dict[str, Any]) -> None:
    """`write_text` of `data` as indented JSON."""
    write_text(path, json.dumps(data, indent=2))


# --- liveness ------------------------------------------------------------------------------------------------
class TrainerLock:
    """The exclusive ``flock`` a trainer holds on RUN_DIR/trainer.lock; the kernel releases it when it dies."""

    def __init__(self, run_dir: Path, fd: int):
        self.run_dir, self._fd, self.holders = run_dir, fd, 1

    def release(self) -> None:
        """Drop one hold; the last one drops the lock.

        The file stays: removing it could let two trainers lock two different files.
        """
        self.holders -= 1
        if self.holders <= 0 and self._fd is not None:
            _HELD.pop(self.run_dir, None)
            os.close(self._fd)  # closing the only descriptor releases the flock
            self._fd = None


_HELD: dict[Path, TrainerLock] = {}  # locks this process holds, by resolved run dir


def _lock_pid(path: Path) -> int | None:
    with contextlib.suppress(OSError, ValueError):
        text = path.read_text().strip()
        return int(text) if text.isdigit() else None
    return None


def hold_lock(run_dir: str | Path) -> TrainerLock:
    """Take RUN_DIR's trainer lock for this process (creating the dir); `RunDirBusy` naming the live pid.

    Taking it again in a process that holds it returns the same lock with one more holder (each `release`s
    once). A `live_pid` probe holds a shared lock for a moment, so a busy answer is retried briefly.
    """
    run_dir = Path(run_dir)
    key = run_dir.resolve()
    if key in _HELD:
        _HELD[key].holders += 1
        return _HELD[key]
    path = run_dir / LOCK
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
    except OSError as exc:
        raise RunFileError(f"{path}: cannot create the trainer's lock ({exc.strerror or exc})") from None
    for attempt in range(20):  # a probe's shared lock lasts microseconds; a trainer's, its life
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            break
        except OSError as exc:
            if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                os.close(fd)
                raise RunFileError(f"{path}: cannot lock ({exc.strerror})") from None
            if attempt == 19:
                os.close(fd)
                raise busy(run_dir, _lock_pid(path)) from None
            time.sleep(0.005)
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    lock = _HELD[key] = TrainerLock(key, fd)
    return lock


def busy(run_dir: Path, pid: int | None) -> RunDirBusy:
    """The one line for a run dir a live trainer holds."""
    who = f"pid {pid}" if pid else "its pid not yet written"
    return RunDirBusy(f"{run_dir} is in use by a live trainer ({who}): stop it first (kill -TERM {pid or 'PID'} "
                      "saves a checkpoint), then --resume or --force", pid)


def live_pid(run_dir: str | Path) -> int | None:
    """The pid of the trainer holding RUN_DIR's lock (0 while it has not written it), or None when none does."""
    path = Path(run_dir) / LOCK
    if path.parent.resolve() in _HELD:
        return os.getpid()
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0))
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return _lock_pid(path) or 0
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def refuse_if_live(run_dir: str | Path) -> None:
    """`RunDirBusy` naming the pid when a trainer other than this process holds RUN_DIR."""
    if Path(run_dir).resolve() in _HELD:
        return
    pid = live_pid(run_dir)
    if pid is not None:
        raise busy(Path(run_dir), pid)


def trainer_info(run_dir: str | Path) -> dict[str, Any] | None:
    """RUN_DIR/trainer.json (pid, host, started, state, iteration, heartbeat; on exit stopped and why), or None."""
    return read_json_or_none(Path(run_dir) / TRAINER)


def trainer_status(run_dir: str | Path) -> tuple[bool, str]:
    """(live, why): whether a trainer holds RUN_DIR now (its lock), and a short account of it."""
    pid = live_pid(run_dir)
    info = trainer_info(run_dir) or {}
    if pid is not None:
        own = bool(pid) and info.get("pid") == pid
        state = ("stopping" if info.get("state") == "stopped" else info.get("state")) if own else "starting"
        it = f", iteration {info.get('iteration')}" if own else ""
        return True, f"trainer pid {pid or '?'} is {state}{it}"
    if not info:
        return False, "no trainer has run in it"
    pid, it = info.get("pid"), info.get("iteration")
    if info.get("state") == "stopped":
        why = f" ({info['reason']})" if info.get("reason") else ""
        return False, f"its trainer (pid {pid}) stopped at iteration {it} on {_clock(info.get('stopped'))}{why}"
    return False, (f"its trainer (pid {pid}) is gone (killed?); last heard of at iteration {it} on "
                   f"{_clock(info.get('heartbeat'))}")


def _clock(t: object) -> str:
    if not isinstance(t, int | float) or isinstance(t, bool):
        return "an unknown date"
    return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(float(t)))
