"""Readers of run dirs: the incremental metrics tail, run discovery, the schedule's state and the demo summary.

Everything here only reads the run dir, through `dexteach.rundir` (its config, run.json, metrics, trainer
state and lock, states/), so the console can never disturb a run. `MetricsTail` reads the metrics from its
last byte offset, never the whole file again. Whether a trainer is live is the run dir's lock
(`rundir.trainer_status`): `run_status` says ``stopped``, with why, for a run no trainer holds.
`schedule_state` shows the stuck detector's window R_u (eq 19) as the trainer logged it (``r_u`` in each
metrics line, `dexteach.rl.schedule.StuckReplay.logged`); the console keeps no bookkeeping of its own.
"""

from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dexteach import rundir
from dexteach.console.paths import relative

CURVE_KEYS = ("iteration", "env_steps", "normalised_return", "success_rate", "success_any_rate", "subtask_done_rate",
              "mean_episode_return", "r_bar", "subtask", "r_u")
EVENT_KEYS = ("iteration", "event", "reason", "subtask", "name", "epochs", "pairs", "thresholds", "measures")
COMMAND_EVENTS = frozenset({"command", "command_rejected", "command_dropped", "command_merged"})  # the teacher's rows


def compact(row: dict[str, Any]) -> dict[str, Any]:
    """What the page needs of one metrics line: the curve values and the events (without bulky stats)."""
    out = {k: row[k] for k in CURVE_KEYS if k in row}
    out["events"] = [{k: e[k] for k in EVENT_KEYS if k in e} for e in row.get("events", []) if isinstance(e, dict)]
    return out


class MetricsTail:
    """Rows of a run's metrics read incrementally by byte offset (a partly written last line waits)."""

    def __init__(self, run_dir: Path):
        self.run_dir, self.offset = run_dir, 0
        self.rows: list[dict[str, Any]] = []
        self.generation = 0  # bumped when the file shrank (replaced): readers start over
        self._lock = threading.Lock()

    def poll(self) -> int:
        """Read what was appended since the last call; returns the number of new rows."""
        with self._lock:
            chunk = rundir.rows_since(self.run_dir, self.offset)
            if chunk.reset:
                self.rows, self.generation = [], self.generation + 1
            self.offset = chunk.offset
            self.rows.extend(compact(row) for row in chunk.rows)
            return len(chunk.rows)

    def since(self, index: int) -> list[dict[str, Any]]:
        """Rows from `index` on."""
        with self._lock:
            return self.rows[index:]


@dataclass
class Run:
    """One run dir under the served folder."""

    root: Path
    path: Path
    tail: MetricsTail = field(init=False)

    def __post_init__(self) -> None:
        self.tail = MetricsTail(self.path)

    @property
    def rel(self) -> str:
        """The run's path relative to the served folder ('.' when the folder is the run)."""
        return relative(self.root, self.path)

    def config(self) -> dict[str, Any]:
        """The run's config (the resolved TrainConfig) as a dict; {} while the trainer has not written it."""
        return rundir.read_json_or_none(self.path / rundir.CONFIG) or {}

    def run_info(self) -> dict[str, Any]:
        """run.json (task, demo paths); {} without one."""
        return rundir.read_json_or_none(self.path / rundir.RUN) or {}

    def label(self) -> dict[str, Any]:
        """Task / method / seed for grouping runs of an experiment folder."""
        cfg = self.config()
        return {"rel": self.rel, "task": cfg.get("task") or self.run_info().get("task") or "?",
                "method": cfg.get("method", "?"), "seed": cfg.get("seed"), "iterations": cfg.get("iterations")}


def discover_runs(root: Path, max_depth: int = 4) -> list[Path]:
    """Run dirs at or below `root` (depth <= max_depth, symlinked folders not followed), sorted."""
    root = root.resolve()
    if rundir.is_run_dir(root):
        return [root]
    found = []
    for dirpath, dirnames, _ in os.walk(root, followlinks=False):
        here = Path(dirpath)
        depth = len(here.relative_to(root).parts)
        dirnames[:] = sorted(d for d in dirnames if not d.startswith(".")
                             and d not in (rundir.TB, rundir.COMMANDS, rundir.STATES))
        if depth and rundir.is_run_dir(here):
            found.append(here)
            dirnames[:] = []
        elif depth >= max_depth:
            dirnames[:] = []
    return found


def _count(r_u: dict[str, Any] | None, key: str, default: int = 0) -> int:
    value = (r_u or {}).get(key)
    return value if rundir.is_int(value) and value >= 0 else default


def _finite(x: Any) -> float | None:
    return float(x) if isinstance(x, int | float) and math.isfinite(x) else None


def schedule_state(rows: list[dict[str, Any]], config: dict[str, Any], subtask_names: list[str] | None = None,
                   last_events: int = 15, trainer: tuple[bool, str] | None = None) -> dict[str, Any]:
    """The schedule at the last metrics line: subtask, r_bar vs r_thre, R_u, status and the last events.

    ``events`` holds the last schedule events and ``commands`` the last teacher command rows, apart, so a burst
    of commands cannot push a subtask switch or added demos out of view. `trainer`: see `run_status`.
    """
    stuck_cfg = config.get("stuck", {}) if isinstance(config.get("stuck"), dict) else {}
    window = int(stuck_cfg.get("window", 100))
    r_u: dict[str, Any] | None = None  # the trainer's last logged R_u state
    thresholds: list[float | None] | None = None
    measures: list[str] | None = None  # per threshold, the metrics key it is compared with (older runs: r_bar)
    subtask = iteration = env_steps = since = None
    r_bar = None
    last: dict[str, Any] = {}
    events: list[dict[str, Any]] = []
    for row in rows:
        evs = row.get("events", [])
        for e in evs:
            if e.get("event") == "thresholds" and isinstance(e.get("thresholds"), list):
                thresholds = [_finite(t) for t in e["thresholds"]]
                ms = e.get("measures")
                measures = [str(m) for m in ms] if isinstance(ms, list) else None
            if e.get("event") in ("subtask_start", "subtask_switch") and isinstance(e.get("subtask"), int):
                subtask, since = e["subtask"], e.get("iteration")
        if "env_steps" in row:
            iteration, env_steps, subtask = row.get("iteration"), row.get("env_steps"), row.get("subtask", subtask)
            r_bar = _finite(row.get("r_bar"))
            last = row
            r_u = row["r_u"] if isinstance(row.get("r_u"), dict) else r_u
        events.extend(evs)
    threshold = measure = None
    if thresholds is not None and isinstance(subtask, int) and subtask < len(thresholds):
        threshold = thresholds[subtask]
        measure = measures[subtask] if measures and subtask < len(measures) else "r_bar"
    # what the threshold is compared with now (R_e full, as the schedule reads it), None before
    value = r_bar if measure in (None, "r_bar") or r_bar is None else _finite(last.get(measure))
    names = list(subtask_names or [])
    return {
        "iteration": iteration or 0,
        "env_steps": env_steps or 0,
        "total_iterations": config.get("iterations"),
        "method": config.get("method"),
        "subtask": subtask,
        "subtask_name": names[subtask] if isinstance(subtask, int) and subtask < len(names) else None,
        "subtask_since": since,
        "num_subtasks": len(names) or None,
        "r_bar": r_bar,
        "threshold": threshold,
        "thresholds": thresholds,
        "measure": measure,
        "value": value,
        "stuck": {"enabled": bool(stuck_cfg.get("enabled", True)), "window": _count(r_u, "window", window),
                  "filled": _count(r_u, "filled"), "best": _finite((r_u or {}).get("best")),
                  "since_best": _count(r_u, "since_best"), "logged": r_u is not None},
        "status": run_status(rows, config, trainer),
        "events": [e for e in events if e.get("event") not in COMMAND_EVENTS][-last_events:][::-1],
        "commands": [e for e in events if e.get("event") in COMMAND_EVENTS][-last_events:][::-1],
    }


def run_status(rows: list[dict[str, Any]], config: dict[str, Any],
               trainer: tuple[bool, str] | None = None) -> dict[str, Any]:
    """What the trainer is doing: starting, training, paused, waiting, finished, or stopped.

    From the last metrics line; `trainer` is `rundir.trainer_status` of the run (None: not known). A run no
    trainer holds that has not finished is ``stopped``, with why (killed, SIGTERM, never started).
    """
    total = config.get("iterations")
    last_iter = next((r["iteration"] for r in reversed(rows) if "env_steps" in r), 0)
    finished = isinstance(total, int) and last_iter >= total
    if trainer is not None and not trainer[0]:
        if finished:
            return {"state": "finished", "text": f"finished all {total} iterations"}
        return {"state": "stopped", "text": f"no trainer is running: {trainer[1]}"}
    if not rows:
        return {"state": "starting", "text": "no metrics yet (the trainer is starting)"}
    last = rows[-1]
    if "env_steps" not in last:  # an events-only line: the trainer blocked right after writing it
        for e in reversed(last.get("events", [])):
            if e.get("event") == "missing_demos" and "waiting" in str(e.get("reason", "")):
                return {"state": "waiting", "text": e.get("reason", ""), "subtask": e.get("subtask"),
                        "waiting_subtask": _waiting_subtask(rows)}
            if e.get("event") == "paused":
                return {"state": "paused", "text": "paused by the teacher: press resume"}
    if finished:
        return {"state": "finished", "text": f"finished all {total} iterations"}
    return {"state": "training", "text": f"training, iteration {last_iter}" + (f" of {total}" if total else "")}


def _waiting_subtask(rows: list[dict[str, Any]]) -> int | None:
    for row in reversed(rows):
        for e in reversed(row.get("events", [])):
            if e.get("event") in ("subtask_start", "subtask_switch") and isinstance(e.get("subtask"), int):
                return e["subtask"]
        if isinstance(row.get("subtask"), int):
            return row["subtask"]
    return None


def heartbeat(run_dir: Path) -> dict[str, Any] | None:
    """The trainer state file (when a trainer wrote one) plus the age of its heartbeat in seconds."""
    data = rundir.trainer_info(run_dir)
    if not data:
        return None
    if isinstance(data.get("heartbeat"), int | float):
        data["age_s"] = round(time.time() - float(data["heartbeat"]), 1)
    return data


def waiting_states(run_dir: Path) -> dict[int, str]:
    """states/waiting_subtask<i>.npz files (the learner's states while it waits for demos), by subtask."""
    out = {}
    folder = run_dir / rundir.STATES
    if folder.is_dir():
        for path in folder.glob("waiting_subtask*.npz"):
            tail = path.stem.removeprefix("waiting_subtask")
            if tail.isdigit() and not path.is_symlink():
                out[int(tail)] = path.relative_to(run_dir).as_posix()
    return out


def demo_paths(run: Run) -> list[str]:
    """The run's demo files: run.json's demos / replay_demos and every file the teacher added (from events)."""
    info, out = run.run_info(), []
    for key in ("demos", "replay_demos"):
        if info.get(key):
            out.append(str(info[key]))
    for row in run.tail.since(0):
        for e in row.get("events", []):
            reason = str(e.get("reason", ""))
            if e.get("event") == "command" and reason.startswith("teacher: add-demos "):
                out.append(reason.removeprefix("teacher: add-demos "))
    return list(dict.fromkeys(out))
