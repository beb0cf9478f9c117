"""`dexteach experiment run | status | report` through the CLI, with a local Ray, at tiny budgets.

The grid (toy + open_scissors, ppo + ibc-rl, one seed; the scissors demos come from the spec's prepare step)
runs once per module; the kill test stops the runner with SIGTERM after a trial's first checkpoint (the trial
checkpoints its last iteration) and runs it again.
The kill test waits on events (a checkpoint and metrics lines, the first run's processes gone), never on a
duration, so a loaded machine only makes it slower; `HANG_S` only stops a hang.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ray")

from dexteach.cli import main  # noqa: E402
from dexteach.rl import ArrayDemos, save_npz, toy_demos  # noqa: E402

# with pytest-xdist, the tests of one module-scoped run share a worker (`--dist loadgroup`), so it runs once
ON_ONE_WORKER_GRID = pytest.mark.xdist_group("experiment-grid")
ON_ONE_WORKER_KILLED = pytest.mark.xdist_group("experiment-killed")

GRID = """
# test grid: two tasks x two methods x one seed
tasks = ["toy", "open_scissors"]
methods = ["ppo", "ibc-rl"]
seeds = [0]
iterations = 4
num_envs = 4
demos = {{ toy = "{root}/toy.npz", open_scissors = "{root}/demos/open_scissors.hdf5" }}
cfg = {{ ppo = {{ num_steps = 16 }}, log = {{ save_interval = 2 }} }}
env = {{ open_scissors = {{ max_episode_steps = 8 }} }}

[resources]
num_cpus = 1
max_retries = 0

[[prepare]]
creates = "{root}/demos/open_scissors.hdf5"
run = "demos synth --task open_scissors --count 1 --out {{creates}}"
"""


def cli(*args, timeout=300, env=None):
    return subprocess.run([sys.executable, "-m", "dexteach.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env)


HANG_S = 1800  # a bound on each wait and run of the kill test, far beyond its time on a loaded machine


def iterations(run_dir: Path, in_flight: bool = False) -> list[int]:
    """The iterations logged in RUN_DIR/metrics.jsonl; ``in_flight``: the file is being written (a last line
    without its newline is not there yet, and no file yet is no iterations)."""
    path = run_dir / "metrics.jsonl"
    if in_flight and not path.is_file():
        return []
    text = path.read_text()
    lines = text.splitlines()
    if in_flight and lines and not text.endswith("\n"):
        lines = lines[:-1]
    rows = [json.loads(line) for line in lines if line.strip()]
    return [r["iteration"] for r in rows if "env_steps" in r]


def _alive_in_session(sid: int, names: tuple[str, ...]) -> list[str]:
    """Command lines of the live processes of session `sid` that contain one of `names` (Linux /proc)."""
    found = []
    for proc in Path("/proc").iterdir():
        try:
            stat = (proc / "stat").read_text()
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:  # gone meanwhile, or not a process
            continue
        state, _ppid, _pgrp, session = stat[stat.rindex(")") + 2:].split()[:4]
        if int(session) == sid and state not in ("Z", "X") and any(n in cmd for n in names):
            found.append(cmd.strip())
    return found


def wait_until(what, why: str, proc: subprocess.Popen | None = None):
    """`what()` once it is truthy (polled), failing with `why` if `proc` ends first or after `HANG_S`."""
    end = time.monotonic() + HANG_S
    while time.monotonic() < end:
        got = what()
        if got:
            return got
        assert proc is None or proc.poll() is None, f"ended while waiting for {why}"
        time.sleep(0.1)
    raise AssertionError(f"no {why} after {HANG_S} s")


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    root = tmp_path_factory.mktemp("grid")
    save_npz(root / "toy.npz", toy_demos(3, max_episode_steps=50))
    spec = root / "grid.toml"
    spec.write_text(GRID.format(root=root))
    out = root / "out"
    t0 = time.monotonic()
    # a stale cluster address (as a `ray start` leaves behind) must not hijack the local run
    proc = cli("experiment", "run", spec, "--out", out, "--max-parallel", 2,
               env={**os.environ, "RAY_ADDRESS": "192.0.2.1:6379"})
    return root, spec, out, proc, time.monotonic() - t0


TRIALS = ["toy/ppo/seed0", "toy/ibc-rl/seed0", "open_scissors/ppo/seed0", "open_scissors/ibc-rl/seed0"]


@ON_ONE_WORKER_GRID
def test_grid_all_trials_finish(grid):
    root, _, out, proc, _ = grid
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (root / "demos" / "open_scissors.hdf5").is_file()  # made by the prepare step
    for key in TRIALS:
        run = out / key
        assert json.loads((run / "done.json").read_text())["iterations"] == 4
        assert iterations(run) == [1, 2, 3, 4]
        assert (run / "git.txt").is_file() and (run / "checkpoint.pt").is_file()
        assert f"{key}: done" in proc.stderr
    # thread counts come from the trial's CPU allotment (1)
    cfg = json.loads((out / "open_scissors/ppo/seed0/config.json").read_text())
    assert cfg["torch_threads"] == 1 and cfg["env_kwargs"]["nthread"] == 1
    assert cfg["env_kwargs"]["max_episode_steps"] == 8 and cfg["ppo"]["num_steps"] == 16
    run_json = json.loads((out / "open_scissors/ibc-rl/seed0/run.json").read_text())
    assert run_json["demos"].endswith("open_scissors.hdf5")
    assert json.loads((out / "open_scissors/ppo/seed0/run.json").read_text())["demos"] is None
    assert "4/4 trials done" in proc.stderr


@ON_ONE_WORKER_GRID
def test_each_done_trial_has_its_final_policy_evaluated_as_dexteach_eval_does(grid):
    _, _, out, _, _ = grid
    for key in TRIALS:
        ev = json.loads((out / key / "eval.json").read_text())
        assert ev["iteration"] == 4 and ev["episodes"] == 64  # the spec's default eval_episodes
        assert ev["mean"]["policy"] == "mean" and ev["sampled"]["policy"] == "sampled"
        assert (out / key / "train.log").read_text().count("--- final evaluation") == 2
    run = out / "open_scissors/ibc-rl/seed0"  # a real task: the same numbers as the command a user types
    ev = json.loads((run / "eval.json").read_text())
    for policy, flag in (("mean", "--deterministic"), ("sampled", "--no-deterministic")):
        # the trial's eval ran with OMP_NUM_THREADS=1; eval pins the run's rollout threads and seeds its draws
        proc = cli("eval", run, "--episodes", 64, flag, env={**os.environ, "OMP_NUM_THREADS": "2"})
        assert proc.returncode == 0, proc.stderr
        assert json.loads(proc.stdout.strip().splitlines()[-1]) == ev[policy]
    assert ev["mean"]["episodes"] == 64 and 0.0 <= ev["sampled"]["success_rate"] <= 1.0


@ON_ONE_WORKER_GRID
def test_status_table_from_files(grid):
    _, _, out, _, _ = grid
    proc = cli("experiment", "status", out)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].split()[:2] == ["trial", "state"]
    for key in TRIALS:
        row = next(line for line in lines if line.startswith(key + " "))
        assert row.split()[1:3] == ["done", "4/4"]
    scissors = next(line for line in lines if line.startswith("open_scissors/ppo/seed0"))
    last = [json.loads(x) for x in (out / "open_scissors/ppo/seed0/metrics.jsonl").read_text().splitlines()][-1]
    assert scissors.split()[3] == f"{last['normalised_return']:.3f}"
    ev = json.loads((out / "open_scissors/ppo/seed0/eval.json").read_text())
    assert scissors.split()[5:8] == [f"{ev['mean']['success_rate']:.3f}", "/", f"{ev['sampled']['success_rate']:.3f}"]
    assert lines[-1] == "4 done (of 4)"


@ON_ONE_WORKER_GRID
def test_status_into_a_closed_pipe_ends_quietly(grid):
    """`dexteach experiment status DIR | head -0`: no traceback, the shell's SIGPIPE status."""
    _, _, out, _, _ = grid
    proc = subprocess.Popen([sys.executable, "-m", "dexteach.cli", "experiment", "status", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before anything is written
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err


@ON_ONE_WORKER_GRID
def test_report_renders_figure_and_table(grid, tmp_path):
    _, _, out, _, _ = grid
    assert main(["experiment", "report", str(out), "--out", str(tmp_path / "rep")]) == 0
    png, md = tmp_path / "rep" / "grid.png", (tmp_path / "rep" / "report.md").read_text()
    assert png.stat().st_size > 10_000
    assert "| group | seeds | final norm. return | its to 50 % | its to 80 % | ratio to ppo (80 %)" in md
    assert "## open_scissors" in md and "## toy" in md and "| ibc-rl | 1 |" in md
    assert "**open_scissors**. Thesis Fig. 6" in md  # the comparison paragraph


@ON_ONE_WORKER_GRID
def test_finished_trials_are_skipped_on_rerun(grid):
    _, spec, out, _, _ = grid
    done_before = {k: (out / k / "done.json").stat().st_mtime_ns for k in TRIALS}
    proc = cli("experiment", "run", spec, "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "4 trials, 4 already done, 0 to run" in proc.stderr
    assert {k: (out / k / "done.json").stat().st_mtime_ns for k in TRIALS} == done_before
    for key in TRIALS:
        assert (out / key / "train.log").read_text().count("--- attempt") == 1


@ON_ONE_WORKER_GRID
def test_a_missing_or_corrupt_evaluation_is_done_again_and_nothing_retrains(grid):
    _, spec, out, _, _ = grid
    evals = {k: (out / k / "eval.json").read_text() for k in TRIALS}
    done_before = {k: (out / k / "done.json").stat().st_mtime_ns for k in TRIALS}
    (out / "toy/ppo/seed0/eval.json").unlink()
    (out / "open_scissors/ppo/seed0/eval.json").write_text('{"iteration": 4, "episodes": 64, "mean": ')  # torn
    proc = cli("experiment", "run", spec, "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "4 trials, 2 already done, 2 to run" in proc.stderr
    assert proc.stderr.count("queued (done; its final policy is evaluated)") == 2
    assert "toy/ppo/seed0: done (its final policy evaluated)" in proc.stderr
    assert {k: (out / k / "eval.json").read_text() for k in TRIALS} == evals  # fixed evaluation seeds
    assert {k: (out / k / "done.json").stat().st_mtime_ns for k in TRIALS} == done_before
    for key in TRIALS:
        assert (out / key / "train.log").read_text().count("--- attempt") == 1  # evaluated, not retrained


@ON_ONE_WORKER_GRID
def test_a_trial_dir_of_another_spec_is_refused(grid):
    root, spec, out, _, _ = grid
    other = root / "other.toml"
    other.write_text(spec.read_text().replace("num_steps = 16 }", "num_steps = 16 }, bc = { epochs = 3 }"))
    before = sorted(p.name for p in (out / "toy/ppo/seed0").iterdir())
    proc = cli("experiment", "run", other, "--out", out)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "was started by a different spec (differs in cfg); use another --out" in proc.stderr
    assert sorted(p.name for p in (out / "toy/ppo/seed0").iterdir()) == before


KILL = """
# ppo is killed mid-way; ibc-rl's demos have no rewards (fine for the spec check, not for eq 14's threshold on
# returns, which switch_on=return selects), so it fails in the trial (Ray retries it once)
tasks = ["toy"]
methods = ["ppo", "ibc-rl"]
seeds = [0]
iterations = 60
num_envs = 8
demos = "{bad}"
cfg = {{ log = {{ save_interval = 2 }}, curriculum = {{ switch_on = "return" }} }}
[resources]
max_retries = 1
"""


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    if not Path("/proc").is_dir():
        pytest.skip("the kill test follows the runner's processes in /proc (Linux), where children die with it")
    root = tmp_path_factory.mktemp("kill")
    spec, out = root / "kill.toml", root / "out"
    save_npz(root / "bad.npz", ArrayDemos(np.zeros((3, 10)), np.zeros((3, 2)), np.zeros(3), np.zeros(3), task="toy"))
    spec.write_text(KILL.format(bad=root / "bad.npz"))
    run = out / "toy/ppo/seed0"
    log = (root / "first.err").open("w")
    first = subprocess.Popen([sys.executable, "-m", "dexteach.cli", "experiment", "run", str(spec), "--out", str(out)],
                             stdout=subprocess.DEVNULL, stderr=log, start_new_session=True)
    try:  # stop it after the first checkpoint (iteration 2) and at least one more iteration, which must not be lost
        wait_until(lambda: (run / "checkpoint.pt").is_file() and len(iterations(run, in_flight=True)) >= 3,
                   "checkpoint and 3 iterations of toy/ppo", first)
        os.kill(first.pid, signal.SIGTERM)
        rc = first.wait(timeout=HANG_S)
    except BaseException:
        os.killpg(first.pid, signal.SIGKILL)  # its Ray with it
        raise
    # the runner waited for its trials' checkpoints; wait for the rest of its Ray (the first run's session, which
    # start_new_session made the runner's), so no trainer of it is left
    wait_until(lambda: not _alive_in_session(first.pid, ("dexteach.cli", "ray::run_trial", "ray::IDLE",
                                                         "default_worker.py")), "end of the first run's trials")
    lines = (run / "metrics.jsonl").read_text().splitlines(keepends=True)
    at_kill, done_at_kill = iterations(run, in_flight=True), (run / "done.json").exists()
    stopped = {"rc": rc, "stderr": (root / "first.err").read_text(), "lines": lines}
    second = cli("experiment", "run", spec, "--out", out, timeout=HANG_S)
    status = cli("experiment", "status", out, timeout=HANG_S)
    return run, at_kill, done_at_kill, second, status, stopped


@ON_ONE_WORKER_KILLED
def test_sigterm_stops_the_run_with_one_line_and_its_trial_checkpoints_its_last_iteration(killed):
    run, at_kill, _, second, _, stopped = killed
    assert stopped["rc"] == 128 + signal.SIGTERM, stopped["stderr"][-2000:]
    assert "SIGTERM received" not in stopped["stderr"]  # Ray's native handler (a C stack) did not run
    assert "stopped by SIGTERM" in stopped["stderr"].splitlines()[-1]
    assert "re-run the same command to resume" in stopped["stderr"].splitlines()[-1]
    log = (run / "train.log").read_text().split("--- attempt 2")[0]
    assert "SIGTERM: stopping after this iteration with a checkpoint" in log and "dexteach train: stopped" in log
    # nothing lost: the resumed attempt kept every iteration logged before the stop, line for line (a redone
    # iteration would log its own timing), and went on from the one after
    assert at_kill == list(range(1, len(at_kill) + 1))
    kept = [line for line in stopped["lines"] if '"env_steps"' in line]
    now = [line for line in (run / "metrics.jsonl").read_text().splitlines(keepends=True) if '"env_steps"' in line]
    assert now[: len(kept)] == kept and len(kept) == len(at_kill)


@ON_ONE_WORKER_KILLED
def test_killed_trial_resumes_from_its_checkpoint(killed):
    run, at_kill, done_at_kill, second, status, _ = killed
    assert 3 <= len(at_kill) < 60 and not done_at_kill
    assert "(was interrupted)" in second.stderr and "resumed from its checkpoint" in second.stderr
    assert "toy/ppo/seed0: done" in second.stderr
    log = (run / "train.log").read_text()
    assert log.count("--- attempt") == 2 and "train --resume" in log.split("--- attempt 2")[1]
    its = iterations(run)
    assert its[-1] == 60 and set(its) == set(range(1, 61))
    assert json.loads((run / "done.json").read_text())["iterations"] == 60
    row = next(line for line in status.stdout.splitlines() if line.startswith("toy/ppo/seed0 "))
    assert row.split()[1:3] == ["done", "60/60"]


@ON_ONE_WORKER_KILLED
def test_failing_trial_is_retried_by_ray_then_reported_failed(killed):
    run, _, _, second, status, _ = killed
    assert second.returncode == 1
    bad = run.parent.parent / "ibc-rl" / "seed0"
    second_run_attempts = (bad / "train.log").read_text().count("--- attempt")
    assert second_run_attempts >= 2  # max_retries = 1: two attempts in the second run alone (more in the first)
    assert json.loads((bad / "state.json").read_text())["state"] == "failed"
    assert not (bad / "done.json").exists()
    failed_line = next(line for line in second.stderr.splitlines() if "toy/ibc-rl/seed0: failed" in line)
    assert "these demos have no rewards" in failed_line
    assert "1 of 2 trials done, 1 failed (re-run the same command to retry them)" in second.stderr
    row = next(line for line in status.stdout.splitlines() if line.startswith("toy/ibc-rl/seed0 "))
    assert row.split()[1] == "failed"


@ON_ONE_WORKER_KILLED
def test_resumed_metrics_have_each_iteration_once(killed):
    run = killed[0]
    assert iterations(run) == list(range(1, 61))


BASE = 'seeds = 1\niterations = 2\nnum_envs = 4\n'


@pytest.mark.parametrize(
    "body, message",
    [
        ('tasks = ["open_scisors"]\nmethods = ["ppo"]\n' + BASE, "unknown task 'open_scisors'"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\nbudget = 3\n' + BASE, "unknown key 'budget'"),
        ('tasks = ["toy"]\nmethods = ["ibc-rl"]\ndemos = "nope.npz:0,2"\n' + BASE, "demo file not found: nope.npz"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\nseeds = 1\niterations = "2"\nnum_envs = 4\n',
         "iterations: must be a positive int, got '2'"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\ncfg = { bc = { epoch = 3 } }\n' + BASE,
         "unknown config key 'bc.epoch'"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\ncfg = { bc = { epochs = 1.5 } }\n' + BASE,
         "bad config value bc.epochs=1.5: expected an int >= 0"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\ncfg = { ppo = { gamma = 1.5 } }\n' + BASE,
         "toy/ppo: bad config value ppo.gamma=1.5: expected a finite float in (0, 1]"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\ncfg = { "ppo.learning_rate" = nan }\n' + BASE,
         "bad config value ppo.learning_rate=nan: expected a finite float > 0"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\ncfg = { filter = { k = 0 } }\n' + BASE, "filter.k=0"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\nnum_envs = 10000000\nseeds = 1\niterations = 2\n', "num_envs=10000000"),
        ('tasks = ["open_scissors"]\nmethods = ["ppo"]\nenv = { clip_obs = -1 }\n' + BASE, "clip_obs=-1"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\nseeds = [0, 0]\niterations = 2\nnum_envs = 4\n',
         "seed 0 is listed twice"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\nseeds = 100000000\niterations = 2\nnum_envs = 4\n',
         "a count of seeds must be in [1, 1000], got 100000000"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\nseeds = [4294967296]\niterations = 2\nnum_envs = 4\n', "seed=4294967296"),
        ('tasks = ["toy"]\nmethods = ["ppo", "dqn"]\n' + BASE, "unknown method 'dqn'"),
        ('tasks = ["open_scissors"]\nmethods = ["ppo"]\nenv = { rewrd = "thesis" }\n' + BASE,
         "unknown config key 'rewrd'"),
        ('tasks = ["toy"]\nmethods = ["ibc-rl"]\n' + BASE, "needs demos"),
        ('tasks = ["toy"]\n' + BASE + '[arms.a]\nmethod = "ppo"\nlr = 1\n', "[arms.a]: unknown key 'lr'"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\n' + BASE + '[resources]\nnum_cpus = 1000\n',
         "a trial asks for 1000 CPUs"),
        ('extends = "base.toml"\nseeds = 1\n', "base.toml, which is not there"),
        ('extends = "bad.toml"\n' + BASE, "a loop"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\neval_episodes = -1\n' + BASE, "eval_episodes must be >= 0"),
        ('tasks = ["toy"]\nmethods = ["ppo"]\neval_episodes = 1.5\n' + BASE,
         "eval_episodes: must be an int >= 0 (0: no final evaluation), got 1.5"),
    ],
)
def test_bad_spec_fails_before_any_trial(tmp_path, capsys, body, message):
    spec = tmp_path / "bad.toml"
    spec.write_text(body)
    assert main(["experiment", "run", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("dexteach experiment run: error: ")
    assert message in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("demos, message", [
    (ArrayDemos(np.zeros((3, 10)), np.zeros((3, 2)), np.zeros(3), np.zeros(3), task="close_door"),
     "holds demos of task 'close_door', not 'toy'"),
    (ArrayDemos(np.zeros((3, 7)), np.zeros((3, 2)), np.zeros(3), np.zeros(3), task="toy"),
     "obs/action dims 7/2, the toy env has 10/2"),
    (b"hello\n", "is not a demo file"),
    (ArrayDemos(np.full((3, 10), np.nan), np.zeros((3, 2)), np.zeros(3), np.zeros(3), task="toy"),
     "'obs' contains NaN"),
])
def test_demo_files_are_checked_before_any_trial(tmp_path, capsys, demos, message):
    """Issue 23: a demo file that does not fit fails the spec in one line, not every trial minutes later."""
    if isinstance(demos, bytes):
        (tmp_path / "d.npz").write_bytes(demos)
    else:
        save_npz(tmp_path / "d.npz", demos)
    spec = tmp_path / "s.toml"
    spec.write_text(f'tasks = ["toy"]\nmethods = ["ppo", "warm-start"]\ndemos = "{tmp_path}/d.npz:0"\n' + BASE)
    assert main(["experiment", "run", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "toy/warm-start demos" in err and message in err, err
    assert not (tmp_path / "out").exists()


def test_a_binary_spec_and_a_base_that_is_one_fail_in_one_line(tmp_path, capsys):
    (tmp_path / "bin.toml").write_bytes(b"\x7fELF\x02\x01\x01\x00\xd0\xff" * 30)
    (tmp_path / "child.toml").write_text('extends = "bin.toml"\n')
    for name in ("bin.toml", "child.toml"):
        assert main(["experiment", "run", str(tmp_path / name), "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.endswith("bin.toml: not a TOML file (not UTF-8 text)"), err
    assert not (tmp_path / "out").exists()


def test_bad_spec_cli_one_line(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text('tasks = ["toy", "close_dor"]\nmethods = ["ppo"]\nseeds = 1\niterations = 2\nnum_envs = 4\n')
    proc = cli("experiment", "run", spec, "--out", tmp_path / "out")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "unknown task 'close_dor'" in proc.stderr
    assert not (tmp_path / "out").exists()


def test_status_of_a_non_experiment_dir(tmp_path, capsys):
    assert main(["experiment", "status", str(tmp_path)]) == 2
    assert "is not an experiment dir" in capsys.readouterr().err


GOOD_RECORD = {"name": "x", "preset": "small", "tasks": ["toy"], "groups": {"ppo": "ppo"},
               "trials": [{"task": "toy", "group": "ppo", "seed": 0, "iterations": 2}]}


@pytest.mark.parametrize("content", [
    b"\x7fELF\x02\x01\xd0\xff" * 20,  # not text
    b'{"trials": ',  # torn
    b"[1, 2]",  # not an object
    json.dumps({**GOOD_RECORD, "trials": [{"task": "toy"}]}).encode(),  # a trial without group, seed, budget
    json.dumps({**GOOD_RECORD, "name": "../../outside"}).encode(),  # the report would write outside its folder
    json.dumps({**GOOD_RECORD, "tasks": ["/etc"]}).encode(),
])
@pytest.mark.parametrize("command", ["status", "report"])
def test_a_corrupt_experiment_record_is_one_line(tmp_path, capsys, content, command):
    (tmp_path / "experiment.json").write_bytes(content)
    assert main(["experiment", command, str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "experiment.json is not an experiment record" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["experiment.json"]  # nothing written


def test_a_sound_experiment_record_passes_the_check(tmp_path, capsys):
    (tmp_path / "experiment.json").write_text(json.dumps(GOOD_RECORD))
    assert main(["experiment", "status", str(tmp_path)]) == 0
    assert "toy/ppo/seed0" in capsys.readouterr().out


def test_core_imports_without_ray_and_run_says_how_to_install_it(tmp_path):
    save_npz(tmp_path / "toy.npz", toy_demos(2))
    spec = tmp_path / "s.toml"
    spec.write_text('tasks = ["toy"]\nmethods = ["ppo"]\n' + BASE)
    code = (
        "import sys; sys.modules['ray'] = None\n"  # as if Ray were not installed
        "import dexteach, dexteach.experiments, dexteach.experiments.report, dexteach.commands.experiment\n"
        "from dexteach.cli import main\n"
        f"sys.exit(main(['experiment', 'run', {str(spec)!r}, '--out', {str(tmp_path / 'out')!r}]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    err = [line for line in proc.stderr.splitlines() if line.startswith("dexteach")]
    assert err == [line for line in err if "needs Ray: pip install 'dexteach[cluster]'" in line] and len(err) == 1
    assert not (tmp_path / "out").exists()


def test_cluster_without_a_node_that_fits_is_said(capsys):
    from dexteach.experiments.runner import _warn_if_no_node_fits

    class FakeRay:
        def __init__(self, nodes):
            self._nodes = nodes

        def nodes(self):
            return self._nodes

    small = {"Alive": True, "Resources": {"CPU": 2.0}}
    big_dead = {"Alive": False, "Resources": {"CPU": 64.0, "GPU": 1.0}}
    _warn_if_no_node_fits(FakeRay([small, big_dead]), 4, 0.0)
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no node of the cluster has 4 CPUs" in err and "largest: 2 CPUs" in err
    _warn_if_no_node_fits(FakeRay([small, {"Alive": True, "Resources": {"CPU": 8.0, "GPU": 1.0}}]), 4, 1.0)
    _warn_if_no_node_fits(FakeRay([small]), 2, 0.0)
    assert capsys.readouterr().err == ""


# two toy trials (warm-start, seeds 0 and 1) at a tiny budget
ONLY = ('tasks = ["toy"]\nmethods = ["warm-start"]\nseeds = 2\niterations = 2\nnum_envs = 4\ndemos = "{root}/toy.npz"\n'
        'cfg = {{ ppo = {{ num_steps = 16 }} }}\n[resources]\nnum_cpus = 1\nmax_retries = 0\n')


def test_only_runs_the_selected_trials_and_a_full_rerun_does_the_rest(tmp_path):
    save_npz(tmp_path / "toy.npz", toy_demos(2, max_episode_steps=50))
    spec, out = tmp_path / "only.toml", tmp_path / "out"
    spec.write_text(ONLY.format(root=tmp_path))
    proc = cli("experiment", "run", spec, "--out", out, "--only", "method=warm-start", "seed=1")
    assert proc.returncode == 0, proc.stderr
    assert "2 trials, 0 already done, 1 to run, 1 left out by --only" in proc.stderr
    assert "experiment only: 1 of 2 trials done, 1 not run (left out by --only)" in proc.stderr  # not "2 of 2"
    assert sorted(p.parent.relative_to(out).as_posix() for p in out.rglob("done.json")) == ["toy/warm-start/seed1"]
    first = (out / "toy/warm-start/seed1/done.json").stat().st_mtime_ns
    proc = cli("experiment", "run", spec, "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "2 trials, 1 already done, 1 to run" in proc.stderr
    assert "experiment only: 2 of 2 trials done\n" in proc.stderr
    assert len(list(out.rglob("done.json"))) == 2
    assert (out / "toy/warm-start/seed1/done.json").stat().st_mtime_ns == first
    assert len(list(out.rglob("eval.json"))) == 2


def test_a_final_evaluation_that_fails_is_reported_in_one_line_and_retried_by_a_rerun(tmp_path):
    save_npz(tmp_path / "toy.npz", toy_demos(2, max_episode_steps=50))
    spec, out = tmp_path / "one.toml", tmp_path / "out"
    spec.write_text(ONLY.format(root=tmp_path).replace("seeds = 2", "seeds = 1"))
    assert cli("experiment", "run", spec, "--out", out).returncode == 0
    run = out / "toy/warm-start/seed0"
    good = (run / "checkpoint.pt").read_bytes()
    (run / "eval.json").unlink()
    (run / "checkpoint.pt").write_bytes(b"not a checkpoint")  # a disk error after the run finished
    proc = cli("experiment", "run", spec, "--out", out)
    assert proc.returncode == 1
    line = next(x for x in proc.stderr.splitlines() if "toy/warm-start/seed0: failed" in x)
    assert "final evaluation (mean policy) failed, exit 2: dexteach eval: error: " in line
    assert "checkpoint.pt: not a checkpoint" in line
    assert not (run / "eval.json").exists() and (run / "done.json").is_file()  # the training stays done
    (run / "checkpoint.pt").write_bytes(good)
    proc = cli("experiment", "run", spec, "--out", out)
    assert proc.returncode == 0 and "1 trials, 0 already done, 1 to run" in proc.stderr
    assert json.loads((run / "eval.json").read_text())["iteration"] == 2
    # a done trial without its checkpoint (a result folder in a fresh clone) is left as it is
    (run / "eval.json").unlink()
    (run / "checkpoint.pt").unlink()
    proc = cli("experiment", "run", spec, "--out", out)
    assert proc.returncode == 0 and "1 trials, 1 already done, 0 to run" in proc.stderr
    assert not (run / "eval.json").exists()


def test_eval_episodes_zero_writes_no_evaluation(tmp_path):
    save_npz(tmp_path / "toy.npz", toy_demos(2, max_episode_steps=50))
    spec, out = tmp_path / "noeval.toml", tmp_path / "out"
    spec.write_text(ONLY.format(root=tmp_path).replace("seeds = 2", "seeds = 1\neval_episodes = 0"))
    proc = cli("experiment", "run", spec, "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert (out / "toy/warm-start/seed0/done.json").is_file() and not list(out.rglob("eval.json"))
    assert "final evaluation" not in (out / "toy/warm-start/seed0/train.log").read_text()


ARMS = ('tasks = ["toy"]\nseeds = 2\niterations = 2\nnum_envs = 4\n[resources]\nnum_cpus = 1\n'
        '[arms.plain]\nlabel = "PPO"\nmethod = "ppo"\n'
        '[arms.slow]\nlabel = "PPO, lower rate"\nmethod = "ppo"\ncfg = { ppo = { learning_rate = 1e-5 } }\n'
        '[arms.ibc]\nlabel = "IBC-RL"\nmethod = "ibc-rl"\ndemos = "toy.npz"\n')


@pytest.mark.parametrize("only, keys", [
    (["method=ppo"], {"toy/plain/seed0", "toy/plain/seed1", "toy/slow/seed0", "toy/slow/seed1"}),
    (["group=slow"], {"toy/slow/seed0", "toy/slow/seed1"}),
    (["method=ppo", "seed=1"], {"toy/plain/seed1", "toy/slow/seed1"}),
    (["group=plain,ibc", "seed=0"], {"toy/plain/seed0", "toy/ibc/seed0"}),
])
def test_only_method_picks_every_arm_of_that_method_and_group_one_arm(tmp_path, only, keys):
    from dexteach.experiments.runner import select_trials
    from dexteach.experiments.spec import load_spec

    save_npz(tmp_path / "toy.npz", toy_demos(2, max_episode_steps=50))
    (tmp_path / "arms.toml").write_text(ARMS.replace('"toy.npz"', f'"{tmp_path}/toy.npz"'))
    trials = load_spec(tmp_path / "arms.toml").trials
    assert {t.key for t in trials} >= keys and len(trials) == 6
    assert select_trials(trials, only) == keys


@pytest.mark.parametrize("only, message", [
    (["colour=red"], "expected task=..., method=..."),
    (["seed"], "expected task=..., method=..."),
    (["method=dqn"], "matches no trial"),
    (["method=warm-start", "seed=7"], "matches no trial"),
])
def test_only_bad_filters_are_one_line(tmp_path, capsys, only, message):
    spec = tmp_path / "only.toml"
    save_npz(tmp_path / "toy.npz", toy_demos(2, max_episode_steps=50))
    spec.write_text(ONLY.format(root=tmp_path))
    assert main(["experiment", "run", str(spec), "--out", str(tmp_path / "out"), "--only", *only]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    assert not (tmp_path / "out").exists()


def _learning(run_dir: Path) -> list[tuple]:
    """Per iteration: what training computed (not its timing)."""
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines() if line.strip()]
    return [(r["iteration"], r["mean_episode_return"], sorted(r["losses"].items())) for r in rows if "env_steps" in r]


def test_a_larger_budget_continues_finished_trials_as_one_longer_run(tmp_path):
    """Raising `iterations` of a finished grid (as experiments/fig5-long.toml does to fig5.toml) resumes each
    trial from its final checkpoint; the result is the run a fresh start at the larger budget gives."""
    save_npz(tmp_path / "toy.npz", toy_demos(2, max_episode_steps=50))
    short, long = tmp_path / "short.toml", tmp_path / "long.toml"
    short.write_text(ONLY.format(root=tmp_path).replace("seeds = 2", "seeds = 1"))
    long.write_text('extends = "short.toml"\niterations = 4\n')  # as the fig5 budget steps extend fig5.toml
    grown, fresh = tmp_path / "grown", tmp_path / "fresh"
    assert cli("experiment", "run", short, "--out", grown).returncode == 0
    proc = cli("experiment", "run", long, "--out", grown)
    assert proc.returncode == 0, proc.stderr
    assert "1 trials, 0 already done, 1 to run" in proc.stderr
    assert "queued (finished 2 iterations; the budget is now 4)" in proc.stderr
    run = grown / "toy/warm-start/seed0"
    assert json.loads((run / "done.json").read_text())["iterations"] == 4
    assert "train --resume" in (run / "train.log").read_text().split("--- attempt")[-1]
    assert json.loads((run / "eval.json").read_text())["iteration"] == 4  # evaluated again at the new budget
    assert cli("experiment", "run", long, "--out", fresh).returncode == 0
    assert iterations(run) == [1, 2, 3, 4]
    assert _learning(run) == _learning(fresh / "toy/warm-start/seed0")  # bit-exact, as `train --resume`
