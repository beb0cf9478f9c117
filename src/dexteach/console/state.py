"""Readers of run dirs: the incremental metrics tail, run discovery, the schedule's state and the demo summary.

Everything here only reads the run dir (config.json, run.json, metrics.jsonl, trainer.json, states/), so the
console can never disturb a run. `MetricsTail` reads metrics.jsonl from its last byte offset, never the whole
file again. `schedule_state` replays the stuck detector's bookkeeping (eq 19) from the metrics lines: R_u is
cleared at every subtask start/switch, gets r_bar once R_e is full, and is cleared again when ``stuck`` fires.
"""

from __future__ import annotations

import json
import math
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dexteach.console.paths import relative

METRICS = "metrics.jsonl"
CURVE_KEYS = ("iteration", "env_steps", "normalised_return", "success_rate", "mean_episode_return", "r_bar",
              "subtask")
EVENT_KEYS = ("iteration", "event", "reason", "subtask", "name", "epochs", "pairs", "thresholds")
RUN_MARKERS = ("config.json", "run.json", METRICS)


def compact(row: dict[str, Any]) -> dict[str, Any]:
    """What the page needs of one metrics line: the curve values and the events (without bulky stats)."""
    out = {k: row[k] for k in CURVE_KEYS if k in row}
    out["events"] = [{k: e[k] for k in EVENT_KEYS if k in e} for e in row.get("events", []) if isinstance(e, dict)]
    return out


class MetricsTail:
    """Rows of metrics.jsonl read incrementally by byte offset (a partly written last line waits)."""

    def __init__(self, path: Path):
        self.path, self.offset = path, 0
        self.rows: list[dict[str, Any]] = []
        self.generation = 0  # bumped when the file shrank (replaced): readers start over
        self._lock = threading.Lock()

    def poll(self) -> int:
        """Read what was appended since the last call; returns the number of new rows."""
        with self._lock:
            try:
                size = self.path.stat().st_size
            except OSError:
                return 0
            if size < self.offset:
                self.offset, self.rows, self.generation = 0, [], self.generation + 1
            if size == self.offset:
                return 0
            with self.path.open("rb") as f:
                f.seek(self.offset)
                chunk = f.read(size - self.offset)
            end = chunk.rfind(b"\n")
            if end < 0:
                return 0
            self.offset += end + 1
            new = []
            for line in chunk[:end].splitlines():
                try:
                    row = json.loads(line)
                except ValueError:
                    continue
                if isinstance(row, dict):
                    new.append(compact(row))
            self.rows.extend(new)
            return len(new)

    def since(self, index: int) -> list[dict[str, Any]]:
        """Rows from `index` on."""
        with self._lock:
            return self.rows[index:]


def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


@dataclass
class Run:
    """One run dir under the served folder."""

    root: Path
    path: Path
    tail: MetricsTail = field(init=False)

    def __post_init__(self) -> None:
        self.tail = MetricsTail(self.path / METRICS)

    @property
    def rel(self) -> str:
        """The run's path relative to the served folder ('.' when the folder is the run)."""
        return relative(self.root, self.path)

    def config(self) -> dict[str, Any]:
        """config.json (the resolved TrainConfig) as a dict; {} while the trainer has not written it."""
        return _read_json(self.path / "config.json")

    def run_info(self) -> dict[str, Any]:
        """run.json (task, demo paths)."""
        return _read_json(self.path / "run.json")

    def label(self) -> dict[str, Any]:
        """Task / method / seed for grouping runs of an experiment folder."""
        cfg = self.config()
        return {"rel": self.rel, "task": cfg.get("task") or self.run_info().get("task") or "?",
                "method": cfg.get("method", "?"), "seed": cfg.get("seed"), "iterations": cfg.get("iterations")}


def is_run_dir(path: Path) -> bool:
    """A folder the trainer writes into (config.json, run.json or metrics.jsonl present)."""
    return any((path / m).is_file() for m in RUN_MARKERS)


def discover_runs(root: Path, max_depth: int = 4) -> list[Path]:
    """Run dirs at or below `root` (depth <= max_depth, symlinked folders not followed), sorted."""
    root = root.resolve()
    if is_run_dir(root):
        return [root]
    found = []
    for dirpath, dirnames, _ in os.walk(root, followlinks=False):
        here = Path(dirpath)
        depth = len(here.relative_to(root).parts)
        dirnames[:] = sorted(d for d in dirnames if not d.startswith(".") and d not in ("tb", "commands", "states"))
        if depth and is_run_dir(here):
            found.append(here)
            dirnames[:] = []
        elif depth >= max_depth:
            dirnames[:] = []
    return found


def _finite(x: Any) -> float | None:
    return float(x) if isinstance(x, int | float) and math.isfinite(x) else None


def schedule_state(rows: list[dict[str, Any]], config: dict[str, Any], subtask_names: list[str] | None = None,
                   last_events: int = 15) -> dict[str, Any]:
    """The schedule at the last metrics line: subtask, r_bar vs r_thre, R_u, status and the last events."""
    stuck_cfg = config.get("stuck", {}) if isinstance(config.get("stuck"), dict) else {}
    window = int(stuck_cfg.get("window", 100))
    r_u: list[float] = []
    thresholds: list[float | None] | None = None
    subtask = iteration = env_steps = since = None
    r_bar = None
    events: list[dict[str, Any]] = []
    for row in rows:
        evs = row.get("events", [])
        kinds = {e.get("event") for e in evs}
        for e in evs:
            if e.get("event") == "thresholds" and isinstance(e.get("thresholds"), list):
                thresholds = [_finite(t) for t in e["thresholds"]]
            if e.get("event") in ("subtask_start", "subtask_switch") and isinstance(e.get("subtask"), int):
                subtask, since = e["subtask"], e.get("iteration")
        if kinds & {"subtask_start", "subtask_switch"}:
            r_u = []
        if "env_steps" in row:
            iteration, env_steps, subtask = row.get("iteration"), row.get("env_steps"), row.get("subtask", subtask)
            r_bar = _finite(row.get("r_bar"))
            if r_bar is not None:
                r_u = (r_u + [r_bar])[-window:]
        if "stuck" in kinds:
            r_u = []
        events.extend(evs)
    best = max(range(len(r_u)), key=lambda i: (r_u[i], -i)) if r_u else None
    threshold = None
    if thresholds is not None and isinstance(subtask, int) and subtask < len(thresholds):
        threshold = thresholds[subtask]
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
        "stuck": {"enabled": bool(stuck_cfg.get("enabled", True)), "window": window, "filled": len(r_u),
                  "best": r_u[best] if best is not None else None,
                  "since_best": (len(r_u) - 1 - best) if best is not None else 0},
        "status": run_status(rows, config),
        "events": events[-last_events:][::-1],
    }


def run_status(rows: list[dict[str, Any]], config: dict[str, Any]) -> dict[str, Any]:
    """What the trainer is doing, from the last metrics line: starting, training, paused, waiting, finished."""
    total = config.get("iterations")
    last_iter = next((r["iteration"] for r in reversed(rows) if "env_steps" in r), 0)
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
    if isinstance(total, int) and last_iter >= total:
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
    """trainer.json (the trainer's liveness file, when the trainer writes one) plus its age in seconds."""
    path = run_dir / "trainer.json"
    data = _read_json(path)
    if not data:
        return None
    try:
        data["age_s"] = round(time.time() - path.stat().st_mtime, 1)
    except OSError:
        pass
    return data


def metrics_age(run_dir: Path) -> float | None:
    """Seconds since metrics.jsonl last changed."""
    try:
        return round(time.time() - (run_dir / METRICS).stat().st_mtime, 1)
    except OSError:
        return None


def waiting_states(run_dir: Path) -> dict[int, str]:
    """states/waiting_subtask<i>.npz files (the learner's states while it waits for demos), by subtask."""
    out = {}
    folder = run_dir / "states"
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
