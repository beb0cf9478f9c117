"""Run a spec's trials with Ray core tasks: one task per trial, ``num_cpus`` from the spec, ``max_retries``.

Why Ray core tasks and not Tune: a trial is a whole ``dexteach train`` run with its own checkpoints, resume
and stopping rule, so Tune's search spaces, schedulers and its own checkpoint/restore layer would duplicate
what the run dir already does. Core tasks give what is needed: placement by CPU (and GPU) request on one
machine or a cluster, re-execution of a failed or lost trial (``max_retries`` with ``retry_exceptions``), and
nothing else to keep in sync. Each attempt looks at its run dir, so a retry resumes from the last checkpoint.

Locally ``ray.init(num_cpus=<CPUs this process may use>)``; ``--address`` joins a running cluster (the
experiment dir must then be on storage every node sees, at the same path). A Ray worker's working directory is
its node's, not the driver's, so each trial gets its run dir as an absolute path and runs in the driver's
working directory (relative ``--out`` and demo paths mean what they mean where the command was typed).
``--max-parallel`` caps how many trials are in flight.
The driver prints one line per trial state change (polling the trial dirs' state files) and, on a terminal, a
tqdm bar over iterations; the ETA uses this session's rate. Ray is an optional extra
(``pip install dexteach[cluster]``).
"""

from __future__ import annotations

import dataclasses
import fcntl
import json
import os
import shlex
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from dexteach import rundir
from dexteach.errors import DexteachError
from dexteach.experiments.spec import Spec, Trial, check_demo_files, demo_file
from dexteach.experiments.trial import DONE, STATE, check_identity, eval_due, run_trial, trial_state
from dexteach.proc import pid_alive
from dexteach.threads import available_cores

EXPERIMENT = "experiment.json"
QUIET_S = 300.0  # without a terminal (no bar), print the overall progress at least this often


def import_ray() -> Any:
    """Ray, or one clear line saying how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise DexteachError("dexteach experiment run needs Ray: pip install 'dexteach[cluster]' "
                            f"(or pip install 'ray>=2.40'); import failed: {exc}") from exc
    return ray


def _warn_if_no_node_fits(ray: Any, cpus: int, gpus: float) -> None:
    """One line when no live node of the cluster can take a trial (Ray then waits, e.g. for its autoscaler)."""
    nodes = [n.get("Resources", {}) for n in ray.nodes() if n.get("Alive")]
    if not any(r.get("CPU", 0) >= cpus and r.get("GPU", 0) >= gpus for r in nodes):
        most = max((r.get("CPU", 0) for r in nodes), default=0)
        print(f"warning: no node of the cluster has {cpus} CPUs and {gpus:g} GPUs for a trial (largest: "
              f"{most:g} CPUs); trials wait until the cluster grows", file=sys.stderr, flush=True)


def prepare(spec: Spec) -> None:
    """Run each prepare step whose output is missing (in order, per task when it names ``{task}``)."""
    for step in spec.prepare:
        tasks = spec.tasks if "{task}" in step.creates + step.run else [None]
        for task in tasks:
            sub = (lambda s, t=task: s if t is None else s.replace("{task}", t))  # noqa: E731
            creates = Path(sub(step.creates))
            if creates.exists():
                continue
            if step.needs and not Path(sub(step.needs)).exists():
                raise DexteachError(f"prepare step for {creates} needs {sub(step.needs)}, which does not exist yet")
            argv = shlex.split(sub(step.run).replace("{creates}", str(creates)))
            print(f"prepare: dexteach {' '.join(argv)}", flush=True)
            rc = subprocess.run([sys.executable, "-m", "dexteach.cli", *argv]).returncode
            if rc != 0 or not creates.exists():
                raise DexteachError(f"prepare step failed (exit {rc}): dexteach {' '.join(argv)}")
    for t in spec.trials:
        for p in (t.demos, t.replay_demos):
            if p is not None and not demo_file(p).exists():
                raise DexteachError(f"{t.key}: demo file not found: {demo_file(p)}")


def write_experiment(spec: Spec, out: Path) -> None:
    """DIR/experiment.json: what the report and status need (groups, labels, trials, budgets)."""
    data = {"name": spec.name, "title": spec.title, "figure": spec.figure, "preset": spec.preset,
            "tasks": spec.tasks, "groups": spec.groups, "eval_episodes": spec.eval_episodes,
            "trials": [dataclasses.asdict(t) for t in spec.trials]}
    tmp = out / f".{EXPERIMENT}.tmp{os.getpid()}"
    tmp.write_text(json.dumps(data, indent=2))
    os.replace(tmp, out / EXPERIMENT)


class _Progress:
    """One line per trial state change (with trials done and an ETA) and, on a terminal, a tqdm bar."""

    def __init__(self, trials: list[Trial], out: Path, states: dict[str, str]):
        from tqdm import tqdm

        self.trials, self.out, self.states = trials, out, dict(states)
        self.total = sum(t.iterations for t in trials)
        self.iters = {t.key: self._iteration(t) for t in trials}
        self.start_iters, self.t0 = sum(self.iters.values()), time.monotonic()
        self.bar = tqdm(total=self.total, initial=self.start_iters, unit="it", file=sys.stderr, dynamic_ncols=True,
                        smoothing=0.05, disable=not sys.stderr.isatty())
        self.last_line = time.monotonic()

    def _iteration(self, t: Trial) -> int:
        row = rundir.last_row(self.out / t.key)
        return 0 if row is None else min(int(row["iteration"]), t.iterations)

    def summary(self) -> str:
        """``k/N trials done, ETA ...`` from this session's iteration rate."""
        done = sum(s == "done" for s in self.states.values())
        now = sum(self.iters.values())
        rate = (now - self.start_iters) / max(time.monotonic() - self.t0, 1e-9)
        eta = "?" if rate <= 0 else time.strftime("%H:%M:%S", time.gmtime((self.total - now) / rate))
        return f"{done}/{len(self.trials)} trials done, {now}/{self.total} iterations, ETA {eta}"

    def say(self, key: str, state: str, extra: str = "") -> None:
        """Print a state change (once per change)."""
        if self.states.get(key) == state:
            return
        self.states[key] = state
        extra = f" {extra}" if extra else ""
        self.bar.write(f"{time.strftime('%H:%M:%S')} {key}: {state}{extra} [{self.summary()}]", file=sys.stderr)
        self.last_line = time.monotonic()
        self.bar.set_description(f"trials {sum(s == 'done' for s in self.states.values())}/{len(self.trials)}")

    def poll(self) -> None:
        """Read every trial's files; report trials that started running; advance the bar."""
        for t in self.trials:
            if self.states.get(t.key) == "queued" and trial_state(self.out / t.key, t.iterations) == "running":
                resumed = (rundir.read_json_or_none(self.out / t.key / "state.json") or {}).get("resumed")
                self.say(t.key, "running", "(resumed from its checkpoint)" if resumed else "")
            it = self._iteration(t)
            if it > self.iters[t.key]:
                self.bar.update(it - self.iters[t.key])
                self.iters[t.key] = it
        if self.bar.disable and time.monotonic() - self.last_line > QUIET_S:  # a log file gets a line now and then
            self.bar.write(f"{time.strftime('%H:%M:%S')} [{self.summary()}]", file=sys.stderr)
            self.last_line = time.monotonic()

    def close(self) -> None:
        """Finish the bar."""
        self.bar.close()


def _was(run_dir: Path, state: str, budget: int) -> str:
    """Why a trial is queued again: its earlier state, the smaller budget it finished at, or its evaluation."""
    if state == "done":
        return "(done; its final policy is evaluated)"
    done = rundir.read_json_or_none(run_dir / DONE) if state == "interrupted" else None
    if done is not None:
        return f"(finished {done.get('iterations')} iterations; the budget is now {budget})"
    return "" if state == "pending" else f"(was {state})"


def select_trials(trials: list[Trial], only: list[str]) -> set[str]:
    """Keys of the trials every ``KEY=V1,V2`` filter of `only` admits.

    Keys: task, method (the trial's ``--method``: every arm that runs it), group (the arm's name in the spec,
    which is the method's unless the spec names its arms), seed.
    """
    keep = {t.key for t in trials}
    for item in only:
        key, sep, values = item.partition("=")
        key = key.strip()
        if not sep or key not in ("task", "method", "group", "seed") or not values.strip():
            raise DexteachError(f"--only {item!r}: expected task=..., method=..., group=... or seed=..., "
                                "values separated by commas")
        wanted = {v.strip() for v in values.split(",")}
        keep &= {t.key for t in trials if str(getattr(t, key)) in wanted}
    if not keep:
        raise DexteachError(f"--only {' '.join(only)} matches no trial of the spec")
    return keep


STOP_WAIT_S = 900.0  # how long a stopped run waits for its trials' last iteration and checkpoint


class _StopSignals:
    """SIGTERM and SIGINT set `signum` (the run loop then stops) instead of killing the driver mid-write."""

    def __init__(self) -> None:
        self.signum = 0
        self._old = {}
        if threading.current_thread() is threading.main_thread():  # handlers can only be set there
            self._old = {sig: signal.signal(sig, self._on) for sig in (signal.SIGTERM, signal.SIGINT)}

    def _on(self, signum: int, _frame: Any) -> None:
        self.signum = self.signum or signum

    def restore(self) -> None:
        """Put the previous handlers back."""
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _stop_trials(ray: Any, spec: Spec, out: Path, refs: dict[Any, Trial], signum: int) -> None:
    """Stop the running trials after their current iteration, each with a checkpoint, and wait for them.

    This host's live trainers get SIGTERM from here (their pid is in the trial's state file); every other trial
    in flight is ``ray.cancel``-ed: a queued one never starts, a running one on another node (or one starting
    here) gets it as a KeyboardInterrupt, which `run_trial` turns into a SIGTERM of its child. Each trainer gets
    one SIGTERM (a second would stop it without its checkpoint). Waits at most `STOP_WAIT_S`; a second signal
    stops the wait (the trainers still checkpoint and exit on their own).
    """
    host, signalled, cancelled, signalled_refs = socket.gethostname(), set(), set(), set()

    def signal_trainers(pending: list[Any]) -> None:
        for ref in pending:  # read again at every poll: an attempt may have started since
            if ref in cancelled:  # its task stops its own child (once: a second SIGTERM would skip the checkpoint)
                continue
            state = rundir.read_json_or_none(out / refs[ref].key / STATE) or {}
            child = state.get("child")
            if state.get("state") == "running" and state.get("host") == host and rundir.is_int(child) \
                    and pid_alive(child):
                if child not in signalled:
                    signalled.add(child)
                    signalled_refs.add(ref)
                    os.kill(child, signal.SIGTERM)
            elif ref not in signalled_refs:  # queued, starting, or on another node: Ray cancels it there
                cancelled.add(ref)
                ray.cancel(ref)

    if refs:
        print(f"experiment {spec.name}: {signal.Signals(signum).name}: stopping {len(refs)} trial(s) in flight "
              "after their current iteration (each writes a checkpoint)", file=sys.stderr, flush=True)
    end = time.monotonic() + STOP_WAIT_S
    waiting = _StopSignals()
    try:
        pending = list(refs)
        while pending and time.monotonic() < end and not waiting.signum:
            signal_trainers(pending)
            _, pending = ray.wait(pending, num_returns=len(pending), timeout=0.5)
    finally:
        waiting.restore()


def run_experiment(spec: Spec, out: Path, address: str | None = None, max_parallel: int | None = None,
                   poll_s: float = 1.0, only: list[str] | None = None) -> int:
    """Run the unfinished trials `only` selects (default: all) into `out`; 0 when done, 1 if any failed.

    SIGTERM or SIGINT stops the run: the running trials checkpoint after their current iteration, the driver
    waits for them (`STOP_WAIT_S`) and returns 128 + the signal's number, as `dexteach train` does.
    """
    chosen = select_trials(spec.trials, only) if only else {t.key for t in spec.trials}
    selected = [t for t in spec.trials if t.key in chosen]
    for t in spec.trials:
        check_identity(t, out / t.key)
    cores = available_cores()
    if address is None and spec.resources.num_cpus > cores:  # Ray would queue it forever
        raise DexteachError(f"a trial asks for {spec.resources.num_cpus} CPUs ([resources] num_cpus) but this "
                            f"machine lets the run use {cores}: lower num_cpus, or use a cluster (--address)")
    def due(t: Trial) -> bool:
        return trial_state(out / t.key, t.iterations) != "done" or eval_due(out / t.key, spec.eval_episodes)

    ray = None
    if any(due(t) for t in selected):
        ray = import_ray()  # before anything is written or prepared
    out.mkdir(parents=True, exist_ok=True)
    lock = (out / ".runner.lock").open("w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        raise DexteachError(f"another `dexteach experiment run` is using {out}") from exc
    prepare(spec)
    check_demo_files(spec, f"spec {spec.name}")  # the prepared files too, before any trial starts
    write_experiment(spec, out)
    states = {t.key: trial_state(out / t.key, t.iterations) for t in spec.trials}
    todo = [t for t in selected if due(t)]
    todo_keys = {t.key for t in todo}
    skipped = sum(states[t.key] == "done" and t.key not in todo_keys for t in spec.trials)
    unchosen = sum(states[t.key] != "done" and t.key not in chosen for t in spec.trials)
    left = f", {unchosen} left out by --only" if unchosen else ""
    print(f"experiment {spec.name}: {len(spec.trials)} trials, {skipped} already done, {len(todo)} to run{left} "
          f"-> {out}", file=sys.stderr, flush=True)
    if not todo:
        return 0
    ray = ray or import_ray()
    threads = spec.resources.num_cpus
    if address:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
        _warn_if_no_node_fits(ray, threads, spec.resources.num_gpus)
    else:
        # address="local": always a fresh local instance, never one a `ray start` left behind
        ray.init(address="local", num_cpus=cores, include_dashboard=False, log_to_driver=False)
    task = ray.remote(run_trial).options(num_cpus=threads, num_gpus=spec.resources.num_gpus,
                                         max_retries=spec.resources.max_retries, retry_exceptions=True)
    cap = max_parallel or len(todo)
    progress = _Progress(selected, out, {t.key: states[t.key] for t in selected})
    for t in todo:
        progress.say(t.key, "queued", _was(out / t.key, states[t.key], t.iterations))
    pending, refs, failed, cwd = list(todo), {}, 0, os.getcwd()
    stop = _StopSignals()  # after ray.init, whose own SIGTERM handler prints a native stack and kills the trials
    try:
        while (pending or refs) and not stop.signum:
            while pending and len(refs) < cap:
                t = pending.pop(0)
                refs[task.remote(dataclasses.asdict(t), str((out / t.key).absolute()), threads, cwd,
                                 spec.eval_episodes)] = t
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=poll_s)
            progress.poll()
            for ref in ready:
                t = refs.pop(ref)
                try:
                    result = ray.get(ref)
                    if result.get("state") == "stopped":  # a signal stopped the trial's trainer, not us: go on
                        if not stop.signum:
                            pending.append(t)
                            progress.say(t.key, "queued", f"(stopped by a signal at iteration "
                                                          f"{result.get('iteration')}; resuming)")
                        continue
                    if result.get("state") == "evaluated":
                        progress.say(t.key, "done", "(its final policy evaluated)")
                        continue
                    progress.say(t.key, "done", f"({result.get('wall_s', 0):.0f} s)")
                except Exception as exc:  # Ray re-raised the trial's last failure after its retries
                    failed += 1
                    progress.say(t.key, "failed", str(exc).strip().splitlines()[-1][:300])
        progress.poll()
        if stop.signum:
            _stop_trials(ray, spec, out, refs, stop.signum)
    finally:
        progress.close()
        ray.shutdown()
        stop.restore()
    if stop.signum:
        done = sum(trial_state(out / t.key, t.iterations) == "done" for t in spec.trials)
        left = [t.key for t in refs.values() if trial_state(out / t.key, t.iterations) == "running"]
        tail = f"; still stopping: {', '.join(left)}" if left else ""
        print(f"experiment {spec.name}: stopped by {signal.Signals(stop.signum).name} ({done} of "
              f"{len(spec.trials)} trials done{tail}); re-run the same command to resume", file=sys.stderr,
              flush=True)
        return 128 + stop.signum
    done = sum(trial_state(out / t.key, t.iterations) == "done" for t in spec.trials)  # from the files, as status
    rest = len(spec.trials) - done - failed
    print(f"experiment {spec.name}: {done} of {len(spec.trials)} trials done"
          + (f", {failed} failed (re-run the same command to retry them)" if failed else "")
          + (f", {rest} not run (left out by --only)" if rest else ""), file=sys.stderr)
    return 1 if failed else 0
