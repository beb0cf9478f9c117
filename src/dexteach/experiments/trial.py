"""One trial: the ``dexteach train`` command it runs, its state read from files, and its execution.

A trial runs as a subprocess ``python -m dexteach.cli train ...`` (the command a user would type, saved in
``trial.json``): its thread variables are set before torch and MuJoCo load, its output goes to ``train.log``, a
crash in native code fails only that process, and the child gets SIGTERM when the Ray worker that started it
dies (Linux ``PR_SET_PDEATHSIG``): it writes a checkpoint after its current iteration and exits, as on a
SIGTERM of its own, so a stopped or killed experiment loses no iteration and leaves no orphan running.

Files in a trial dir besides the run's own (`dexteach.rundir`: config, metrics, checkpoint, lock ...):
``trial.json`` (the trial's identity and last command), ``state.json`` (running / failed, attempt, host, pid),
``train.log`` and, written atomically when the run reached its budget, ``done.json``. The state is decided
from these files alone: done (done.json covers the budget), running, interrupted (checkpoint or metrics but
not running), failed, pending (nothing yet).

A done trial then gets ``eval.json``: its final checkpoint rolled out by ``dexteach eval`` with the mean and
with the sampled policy over the spec's ``eval_episodes`` (fixed evaluation seeds, the task's reset
distribution). Why: the training curve's success and return come from a policy that changes every
iteration, and a frozen checkpoint can do much better or worse (grasp_and_place, 2026-12-24: a trial whose
training window ended at success 0.18 evaluates to 64/64 with its mean action; another's 0.11 to 1/64
sampled); what a user takes away is the checkpoint. An ``eval.json`` of another iteration or episode count
(the budget grew, the spec changed) is done again.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from dexteach import rundir
from dexteach.errors import DexteachError
from dexteach.experiments.spec import Trial
from dexteach.proc import die_with_parent_by, pid_alive

DONE, STATE, TRIAL, LOG, EVAL = "done.json", "state.json", "trial.json", "train.log", "eval.json"
#: eval.json's entries: the policy -> its `dexteach eval` flag
POLICIES = {"mean": "--deterministic", "sampled": "--no-deterministic"}
#: `dexteach train` stopped by SIGTERM or SIGINT: after a checkpoint (143, 130), or before its handler was set
#: (killed by the signal: Popen's -15, -2)
STOPPED_RC = (128 + signal.SIGTERM, 128 + signal.SIGINT, -signal.SIGTERM, -signal.SIGINT)
KEEP_ON_RESTART = {TRIAL, STATE, LOG}


def trial_state(run_dir: Path, budget: int) -> str:
    """The state (done, running, interrupted, failed or pending) from the trial dir's files alone."""
    run_dir = Path(run_dir)
    done = rundir.read_json_or_none(run_dir / DONE)
    if done is not None and int(done.get("iterations", -1)) >= budget:
        return "done"
    if rundir.live_pid(run_dir) is not None:
        return "running"
    state = rundir.read_json_or_none(run_dir / STATE) or {}
    if state.get("state") == "running":
        if state.get("host") != socket.gethostname():
            return "running"  # another node's trainer: its lock is not visible here
        child = state.get("child") or state.get("pid", 0)
        return "running" if rundir.is_int(child) and pid_alive(child) else "interrupted"  # alive: not locked yet
    if state.get("state") == "failed":
        return "failed"
    if (run_dir / rundir.CHECKPOINT).is_file() or rundir.has_metrics(run_dir) or done is not None:
        return "interrupted"
    return "pending"


def eval_due(run_dir: Path, episodes: int) -> bool:
    """Whether a done trial still needs its final evaluation: none yet, or one of another iteration or size.

    Not without its checkpoint (a committed result folder in a fresh clone: checkpoints are not committed).
    """
    done = rundir.read_json_or_none(Path(run_dir) / DONE)
    if episodes <= 0 or done is None or not (Path(run_dir) / rundir.CHECKPOINT).is_file():
        return False
    ev = rundir.read_json_or_none(Path(run_dir) / EVAL)
    return not (isinstance(ev, dict) and ev.get("iteration") == done.get("iterations")
                and ev.get("episodes") == episodes and all(isinstance(ev.get(p), dict) for p in POLICIES))


def read_eval(run_dir: Path) -> dict[str, dict[str, Any]] | None:
    """The trial's eval.json entries (policy -> its numbers) when they evaluated its final iteration, else None."""
    done = rundir.read_json_or_none(Path(run_dir) / DONE)
    ev = rundir.read_json_or_none(Path(run_dir) / EVAL)
    if not isinstance(ev, dict) or done is None or ev.get("iteration") != done.get("iterations"):
        return None
    got = {p: ev[p] for p in POLICIES if isinstance(ev.get(p), dict)}
    return got if len(got) == len(POLICIES) else None


def eval_number(ev: dict[str, Any] | None, policy: str, key: str) -> float | None:
    """One number of `read_eval`'s entries (e.g. ``"sampled", "success_rate"``), or None when absent or not one."""
    value = (ev or {}).get(policy, {}).get(key)
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def evaluate_trial(run_dir: Path, episodes: int, threads: int, cwd: str | None = None) -> dict[str, Any]:
    """Roll the done trial's checkpoint out with each policy (``dexteach eval``, a child each); write eval.json.

    The children's output goes to ``train.log``; one that fails raises with its last line (eval.json untouched).
    """
    out = Path(run_dir)
    done = rundir.read_json_or_none(out / DONE) or {}
    result: dict[str, Any] = {"iteration": done.get("iterations"), "episodes": episodes}
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    with (out / LOG).open("a") as log:
        for policy, flag in POLICIES.items():
            argv = ["eval", str(out), "--episodes", str(episodes), flag]
            log.write(f"--- final evaluation on {socket.gethostname()}: dexteach {' '.join(argv)}\n")
            log.flush()
            proc = subprocess.run([sys.executable, "-m", "dexteach.cli", *argv], stdout=subprocess.PIPE,
                                  stderr=log, text=True, env=env, cwd=cwd,
                                  preexec_fn=die_with_parent_by(signal.SIGTERM))
            log.write(proc.stdout)
            lines = proc.stdout.strip().splitlines()
            try:
                result[policy] = json.loads(lines[-1]) if proc.returncode == 0 and lines else None
            except json.JSONDecodeError:
                result[policy] = None
            if not isinstance(result[policy], dict):
                log.flush()
                tail = (out / LOG).read_text(errors="replace").strip().splitlines()[-1:] or [""]
                raise RuntimeError(f"final evaluation ({policy} policy) failed, exit {proc.returncode}: "
                                   f"{tail[0][-300:]}")  # the runner's line names the trial
    rundir.write_json(out / EVAL, result)
    return result


def train_argv(trial: Trial, run_dir: Path, threads: int) -> list[str]:
    """The ``dexteach train`` arguments: a fresh start, or ``--resume`` when the dir has a checkpoint."""
    if (run_dir / rundir.CHECKPOINT).is_file():
        return ["train", "--resume", str(run_dir), "--iterations", str(trial.iterations), "--no-progress"]
    argv = ["train", "--task", trial.task, "--method", trial.method, "--preset", trial.preset,
            "--seed", str(trial.seed), "--iterations", str(trial.iterations), "--num-envs", str(trial.num_envs),
            "--out", str(run_dir), "--no-progress"]
    if not trial.tensorboard:
        argv.append("--no-tensorboard")
    if trial.demos:
        argv += ["--demos", trial.demos]
    if trial.replay_demos:
        argv += ["--replay-demos", trial.replay_demos]
    if trial.task != "toy":
        env = {"nthread": threads, **trial.env}
        argv += ["--env", *(f"{k}={json.dumps(v)}" for k, v in env.items())]
    cfg = {"torch_threads": threads, **trial.cfg}
    argv += ["--cfg", *(f"{k}={json.dumps(v)}" for k, v in cfg.items())]
    return argv


def check_identity(trial: Trial, run_dir: Path) -> None:
    """Refuse to continue a trial dir that another spec (other task, method, overrides ...) started."""
    old = rundir.read_json_or_none(run_dir / TRIAL)
    if old is None:
        return
    new = trial.identity()
    diff = sorted(k for k in new if old.get("identity", {}).get(k) != new[k])
    if diff:
        raise DexteachError(f"{run_dir} was started by a different spec (differs in {', '.join(diff)}); "
                            "use another --out")


def _fresh_start(run_dir: Path) -> None:
    """Remove what an attempt killed before its first checkpoint left (at most one checkpoint interval)."""
    import shutil

    for p in run_dir.iterdir():
        if p.name in KEEP_ON_RESTART:
            continue
        shutil.rmtree(p) if p.is_dir() else p.unlink()


def run_trial(trial_data: dict[str, Any], run_dir: str, threads: int, cwd: str | None = None,
              eval_episodes: int = 0) -> dict[str, Any]:
    """Run (or resume) one trial to its budget; write done.json and eval.json; raise on failure (Ray retries).

    eval.json: `evaluate_trial` with `eval_episodes` > 0; a done trial whose evaluation is due only evaluates.

    A child stopped by SIGTERM or SIGINT (it checkpointed) is no failure: state ``stopped``, nothing raised, so
    Ray does not retry it; the driver resumes it or, when the driver itself is stopping, leaves it.

    ``cwd``: where the ``dexteach train`` child runs (the driver's working directory, so the trial's relative demo
    paths resolve as in the spec; default: this process's).
    """
    trial, out = Trial(**trial_data), Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    if trial_state(out, trial.iterations) == "done":
        if eval_due(out, eval_episodes):
            evaluate_trial(out, eval_episodes, threads, cwd)
            return {"key": trial.key, "state": "evaluated"}
        return {"key": trial.key, "state": "skipped"}
    resume = (out / rundir.CHECKPOINT).is_file()
    if not resume:
        _fresh_start(out)
    argv = train_argv(trial, out, threads)
    prev = rundir.read_json_or_none(out / STATE) or {}
    attempt = int(prev.get("attempt", 0)) + 1
    rundir.write_json(out / TRIAL, {"identity": trial.identity(), "iterations": trial.iterations,
                              "command": ["dexteach", *argv]})
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    t0 = time.time()
    with (out / LOG).open("a") as log:
        log.write(f"--- attempt {attempt} on {socket.gethostname()}: dexteach {' '.join(argv)}\n")
        log.flush()
        child = subprocess.Popen([sys.executable, "-m", "dexteach.cli", *argv], stdout=log,
                                 stderr=subprocess.STDOUT, env=env, cwd=cwd,
                                 preexec_fn=die_with_parent_by(signal.SIGTERM))  # checkpoints, then exits
        rundir.write_json(out / STATE, {"state": "running", "attempt": attempt, "host": socket.gethostname(),
                                  "pid": os.getpid(), "child": child.pid, "resumed": resume, "since": t0})
        try:
            rc = child.wait()
        except KeyboardInterrupt:  # ray.cancel from a stopping driver on another host: stop the child cleanly
            child.send_signal(signal.SIGTERM)
            rc = child.wait()
    row = rundir.last_row(out)
    reached = -1 if row is None else int(row["iteration"])
    if rc in STOPPED_RC and reached < trial.iterations:  # stopped by a signal after a checkpoint: no failure
        rundir.write_json(out / STATE, {"state": "stopped", "attempt": attempt, "host": socket.gethostname(),
                                        "exit": rc, "iteration": reached})
        return {"key": trial.key, "state": "stopped", "iteration": reached}
    if rc != 0 or reached < trial.iterations:
        tail = (out / LOG).read_text(errors="replace").strip().splitlines()[-1:] or [""]
        rundir.write_json(out / STATE, {"state": "failed", "attempt": attempt, "host": socket.gethostname(),
                                  "exit": rc, "error": tail[0][-300:]})
        raise RuntimeError(f"{trial.key}: exit {rc} at iteration {reached}: {tail[0][-300:]}")
    wall = time.time() - t0 + float((rundir.read_json_or_none(out / DONE) or {}).get("wall_s", 0.0))
    done = {"iterations": reached, "wall_s": wall, "attempts": attempt, "finished": time.time(),
            "trial": dataclasses.asdict(trial)}
    rundir.write_json(out / DONE, done)
    rundir.write_json(out / STATE, {"state": "done", "attempt": attempt, "host": socket.gethostname()})
    if eval_due(out, eval_episodes):
        evaluate_trial(out, eval_episodes, threads, cwd)
    return {"key": trial.key, "state": "done", "resumed": resume, "wall_s": wall}
