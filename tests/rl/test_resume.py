"""Resume and run directories on real tasks, and untrusted run files (dexteach issue 8).

The kill-and-resume test runs the real ``dexteach train`` CLI in subprocesses on every simulator task: a run
SIGKILLed after a checkpoint and resumed must log the same metrics as an uninterrupted run, each iteration once.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

import dexteach
from dexteach import rundir
from dexteach.cli import main
from dexteach.rl import runio
from dexteach.rl.actor_critic import ActorCritic
from dexteach.rl.config import PolicyConfig, to_dict

SIM_TASKS = sorted(dexteach.TASKS)
DEXTEACH = [sys.executable, "-m", "dexteach.cli"]


def _cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([*DEXTEACH, *args], capture_output=True, text=True, timeout=timeout, env=os.environ.copy())


# --- set_state on a fresh env -----------------------------------------------------------------------------
@pytest.mark.parametrize("task", SIM_TASKS)
def test_set_state_on_fresh_env_auto_resets(task):
    """A fresh env given another's state (no reset) steps through episode ends exactly like the original."""
    a = dexteach.make_vec(task, 2, max_episode_steps=6)
    a.reset()
    zeros = torch.zeros(2, a.action_dim)
    for _ in range(4):
        a.step(zeros)
    b = dexteach.make_vec(task, 2, max_episode_steps=6)
    b.set_state(a.get_state())
    ends = 0
    for _ in range(10):  # two episode ends (steps 2 and 8 from here)
        oa, ra, _, trunc_a, _ = a.step(zeros)
        ob, rb, _, trunc_b, _ = b.step(zeros)
        assert torch.equal(oa, ob) and torch.equal(ra, rb) and torch.equal(trunc_a, trunc_b)
        ends += int(trunc_b.any())
    assert ends == 2


# --- kill and resume, every task ----------------------------------------------------------------------------
SMALL_NETS = ("policy.actor_hidden=[64,64]", "policy.critic_hidden=[64,64]")  # fast updates: the tests check I/O


def _train_args(task: str, out: Path, iterations: int) -> list[str]:
    return ["train", "--task", task, "--method", "ppo", "--preset", "small", "--num-envs", "4", "--seed", "0",
            "--iterations", str(iterations), "--env", "max_episode_steps=10",
            "--cfg", "log.save_interval=2", "torch_threads=1", "ppo.num_steps=8", *SMALL_NETS,
            "ppo.schedule=linear", "ppo.target_kl=0.01",  # both derive from the iteration and rollout: exact resume
            "log.keep_every=3",  # policies kept at 3 and 6: the killed run writes 3 before or after its kill
            "ppo.value_norm=true", "ppo.grad_clip=separate",  # the value moments must come back with the checkpoint
            "--no-progress", "--no-tensorboard", "--out", str(out)]


def _rows(run: Path) -> list[dict]:
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
    return [{k: v for k, v in r.items() if k not in ("events", "steps_per_s")} for r in rows if "env_steps" in r]


@pytest.mark.slow
@pytest.mark.parametrize("task", SIM_TASKS)
def test_kill_and_resume_matches_uninterrupted(task, tmp_path):
    total = 6
    straight_run, killed_run = tmp_path / "straight", tmp_path / "killed"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    straight = subprocess.Popen([*DEXTEACH, *_train_args(task, straight_run, total)], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    killed = subprocess.Popen([*DEXTEACH, *_train_args(task, killed_run, total)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    metrics = killed_run / "metrics.jsonl"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and killed.poll() is None:  # kill after the iteration-2 checkpoint
        if metrics.is_file() and metrics.read_text().count("\n") >= 3 and (killed_run / "checkpoint.pt").is_file():
            break
        time.sleep(0.005)
    killed.send_signal(signal.SIGKILL)
    assert killed.wait(30) == -signal.SIGKILL, "the run ended before it could be killed"
    at = runio.load_checkpoint(killed_run / "checkpoint.pt")["iteration"]
    assert 2 <= at < total
    with metrics.open("a") as f:  # a torn last line, as a kill inside a write leaves it
        f.write('{"iteration": 99, "env_st')
    (killed_run / ".checkpoint.pt.tmp999999999").write_bytes(b"")  # a stale temp file of a dead writer
    (killed_run / "policies").mkdir(exist_ok=True)
    (killed_run / "policies" / ".iteration_3.pt.tmp999999999").write_bytes(b"")  # ... and of a kept policy
    resumed = _cli("train", "--resume", str(killed_run), "--iterations", str(total), "--no-progress")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert straight.wait(120) == 0, straight.stderr.read()[-2000:]
    want, got = _rows(straight_run), _rows(killed_run)
    assert [r["iteration"] for r in got] == list(range(1, total + 1))
    assert sum(r["episodes"] for r in got[at:]) > 0  # the resumed part went past an episode end
    for w, g in zip(want, got, strict=True):
        assert g == w, f"iteration {g['iteration']} differs after the resume"
    # the small preset's 1e-4 annealed over the 6 iterations, the resumed ones included; the KL stop logs its steps
    assert [r["losses"]["learning_rate"] for r in got] == pytest.approx([1e-4 * (1 - k / total) for k in range(total)])
    assert all(1 <= r["losses"]["steps"] <= 20 for r in got)
    assert not (killed_run / ".checkpoint.pt.tmp999999999").exists()
    for it in (3, total):  # the kept policies are the uninterrupted run's, and eval reads them
        mine, theirs = (runio.load_checkpoint(r / "policies" / f"iteration_{it}.pt")
                        for r in (killed_run, straight_run))
        assert mine["iteration"] == it and mine["ppo"]["policy"].keys() == theirs["ppo"]["policy"].keys()
        assert all(torch.equal(mine["ppo"]["policy"][k], theirs["ppo"]["policy"][k]) for k in mine["ppo"]["policy"])
    assert sorted(p.name for p in (killed_run / "policies").iterdir()) == ["iteration_3.pt", f"iteration_{total}.pt"]
    kept, last = (_cli("eval", str(killed_run), "--episodes", "2", *it) for it in (("--iteration", str(total)), ()))
    assert kept.returncode == 0 and last.returncode == 0, kept.stderr + last.stderr
    assert json.loads(kept.stdout) == json.loads(last.stdout)  # the last kept policy is the checkpoint's
    early = json.loads(_cli("eval", str(killed_run), "--episodes", "2", "--iteration", "3").stdout)
    assert early["iteration"] == 3 and json.loads(last.stdout)["iteration"] == total
    curve = _cli("eval", str(killed_run), "--episodes", "2", "--kept")  # every kept policy, as one call each
    assert [json.loads(x) for x in curve.stdout.splitlines()] == [early, json.loads(kept.stdout)]


# --- run dirs (toy task, in process) -----------------------------------------------------------------------
def _toy(out: Path, *extra: str, iterations: int = 2, cfg: tuple[str, ...] = ()) -> int:
    return main(["train", "--task", "toy", "--method", "ppo", "--preset", "small", "--iterations", str(iterations),
                 "--num-envs", "8", "--cfg", "log.save_interval=1", *SMALL_NETS, *cfg, "--out", str(out),
                 "--no-progress", "--no-tensorboard", *extra])


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("toy") / "run"
    assert _toy(run) == 0
    return run


def _copy(run: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(run, dst)
    return dst


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    return err


def test_fresh_train_into_a_run_dir_refuses_then_force_starts_over(toy_run, tmp_path, capsys):
    run = _copy(toy_run, tmp_path)
    before = (run / "metrics.jsonl").read_bytes()
    assert _toy(run) == 2
    err = _one_line_error(capsys)
    assert "already holds a run" in err and "--force" in err
    assert (run / "metrics.jsonl").read_bytes() == before  # nothing lost
    (run / "tb").mkdir()
    assert _toy(run, "--force", iterations=3) == 0
    assert [r["iteration"] for r in _rows(run)] == [1, 2, 3]
    assert not (run / "tb").exists()


def test_force_with_bad_input_keeps_the_old_run(toy_run, tmp_path, capsys):
    run = _copy(toy_run, tmp_path)
    before = (run / "checkpoint.pt").read_bytes()
    assert _toy(run, "--force", "--demos", str(tmp_path / "missing.npz")) == 2
    _one_line_error(capsys)
    assert (run / "checkpoint.pt").read_bytes() == before


def test_resume_refuses_flags_it_keeps(toy_run, tmp_path, capsys):
    run = _copy(toy_run, tmp_path)
    args = ["train", "--resume", str(run), "--iterations", "3", "--no-progress"]
    assert main([*args, "--seed", "3", "--num-envs", "4", "--method", "ibc-rl", "--cfg", "ppo.gamma=0.9"]) == 2
    err = _one_line_error(capsys)
    for flag in ("--seed", "--num-envs", "--method", "--cfg"):
        assert flag in err
    assert main([*args, "--device", "meta"]) == 2
    assert "--device meta differs" in _one_line_error(capsys)
    assert main(["train", "--resume", str(run), "--iterations", "1"]) == 2
    assert "below the checkpoint's iteration 2" in _one_line_error(capsys)
    assert main([*args, "--device", "cpu"]) == 0
    assert [r["iteration"] for r in _rows(run)] == [1, 2, 3]


def test_stale_temp_files_are_cleaned(tmp_path):
    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead = int(done.stdout)
    stale = tmp_path / f".checkpoint.pt.tmp{dead}"
    live = tmp_path / f".metrics.jsonl.tmp{os.getppid()}"
    other = tmp_path / "notes.tmp1"
    for p in (stale, live, other):
        p.write_bytes(b"")
    assert runio.clean_stale_tmp(tmp_path) == [stale]
    assert not stale.exists() and live.exists() and other.exists()


# --- metrics.jsonl after a resume ----------------------------------------------------------------------------
def test_truncate_metrics_by_offset_and_by_iteration(tmp_path):
    path = tmp_path / "metrics.jsonl"
    lines = [json.dumps({"iteration": i, "env_steps": 10 * i}) + "\n" for i in (1, 2, 3)]
    path.write_text("".join(lines) + '{"iteration": 4, "en')
    rundir.truncate_metrics(tmp_path, len(lines[0]) + len(lines[1]), 2)
    assert path.read_text() == lines[0] + lines[1]
    path.write_text("".join(lines) + '{"iteration": 4, "en')
    rundir.truncate_metrics(tmp_path, 5, 2)  # not a line end: fall back to the iteration, torn line dropped
    assert path.read_text() == lines[0] + lines[1]


def test_torn_last_line_does_not_swallow_the_next_record(tmp_path):
    (tmp_path / "metrics.jsonl").write_text('{"iteration": 1}\n{"iteration": 2, "en')
    w = runio.MetricsWriter(tmp_path, tensorboard=False)
    w.write({"iteration": 3})
    w.close()
    assert (tmp_path / "metrics.jsonl").read_text().splitlines()[-1] == '{"iteration": 3}'


def test_checkpoint_stores_metrics_offset(toy_run):
    state = runio.load_checkpoint(toy_run / "checkpoint.pt")
    assert state["metrics_offset"] == (toy_run / "metrics.jsonl").stat().st_size


def test_resume_truncates_metrics_logged_after_the_checkpoint(toy_run, tmp_path, capsys):
    run = _copy(toy_run, tmp_path)
    with (run / "metrics.jsonl").open("a") as f:  # what a run killed after iteration 3's metrics left
        f.write(json.dumps({"iteration": 3, "env_steps": 0, "episodes": 0}) + "\n" + '{"iterat')
    assert main(["train", "--resume", str(run), "--iterations", "4", "--no-progress"]) == 0
    assert [r["iteration"] for r in _rows(run)] == [1, 2, 3, 4]
    assert all(r["env_steps"] > 0 for r in _rows(run))


# --- untrusted files -----------------------------------------------------------------------------------------
class _Evil:
    """Unpickling this calls open(marker, 'w'): the file appears only if the loader runs code."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _evil_run(tmp_path: Path, task: str) -> tuple[Path, Path]:
    """A run dir for `task` whose checkpoint.pt would create `marker` when unpickled."""
    from dexteach.rl.config import small

    run, marker = tmp_path / "evil", tmp_path / "marker"
    run.mkdir()
    cfg = small()
    cfg.task = task
    (run / "config.json").write_text(json.dumps(to_dict(cfg)))
    (run / "run.json").write_text(json.dumps({"task": task, "demos": None, "replay_demos": None}))
    torch.save({"iteration": 1, "ppo": {"policy": {"w": _Evil(marker)}}}, run / "checkpoint.pt")
    return run, marker


@pytest.mark.parametrize("how", ["eval", "train --resume", "demos synth --expert"])
def test_crafted_checkpoint_is_refused_and_runs_nothing(tmp_path, how):
    task = "toy" if how != "demos synth --expert" else "open_scissors"
    run, marker = _evil_run(tmp_path, task)
    args = {
        "eval": ["eval", str(run), "--episodes", "1"],
        "train --resume": ["train", "--resume", str(run), "--no-progress"],
        "demos synth --expert": ["demos", "synth", "--task", task, "--expert", str(run), "--count", "1",
                                 "--out", str(tmp_path / "d.npz")],
    }[how]
    out = _cli(*args)
    err = out.stderr.strip()
    assert out.returncode == 2 and err.count("\n") == 0, err
    assert "checkpoint.pt: refused" in err and "(io.open)" in err
    assert not marker.exists()


@pytest.fixture(scope="module")
def others(tmp_path_factory) -> dict[str, Path]:
    """Checkpoints of toy runs with another net size and another env count."""
    root = tmp_path_factory.mktemp("others")
    assert _toy(root / "net", iterations=1, cfg=("policy.actor_hidden=[16]",)) == 0
    assert _toy(root / "envs", "--num-envs", "4", iterations=1) == 0
    return {"other net size": root / "net" / "checkpoint.pt", "other num envs": root / "envs" / "checkpoint.pt"}


def _bad_checkpoint(case: str, run: Path, others: dict[str, Path]) -> None:
    ckpt = run / "checkpoint.pt"
    data = ckpt.read_bytes()
    if case == "empty":
        ckpt.write_bytes(b"")
    elif case == "truncated":
        ckpt.write_bytes(data[: len(data) // 2])
    elif case == "random bytes":
        ckpt.write_bytes(np.random.default_rng(0).bytes(4096))
    elif case == "a list":
        torch.save([1, 2, 3], ckpt)
    elif case == "old numpy pickle":  # numpy arrays pickled as such, as dexteach wrote them before
        torch.save(runio.load_checkpoint(ckpt), ckpt)
    elif case == "no policy":
        torch.save({"iteration": 2, "ppo": {}}, ckpt)
    elif case in ("other net size", "other num envs"):
        shutil.copy(others[case], ckpt)
    elif case == "other task":  # the policy of a task with another observation size
        state = runio.load_checkpoint(ckpt)
        state["ppo"]["policy"] = ActorCritic(33, 2, PolicyConfig(actor_hidden=(64, 64),
                                                                 critic_hidden=(64, 64))).state_dict()
        runio.save_checkpoint(state, ckpt)
    else:
        raise AssertionError(case)


CHECKPOINT_CASES = {  # case -> what the one line says
    "empty": "empty checkpoint file",
    "truncated": "truncated or corrupt",
    "random bytes": "checkpoint.pt: not a",
    "old numpy pickle": "refused: the checkpoint asks to load a Python object (numpy.",
    "a list": "holds a list",
    "no policy": "no policy weights",
    "other net size": "do not fit this run's network",
    "other task": "do not fit this run's network",
}
RESUME_ONLY = {"other num envs": "observations are (4, 10), this run's env gives (8, 10)"}


BAD_CHECKPOINT_RUNS = [(c, cmd) for c in sorted(CHECKPOINT_CASES) for cmd in ("eval", "train --resume")] + [
    (c, "train --resume") for c in sorted(RESUME_ONLY)]  # eval builds an env of its own size


@pytest.mark.parametrize(("case", "command"), BAD_CHECKPOINT_RUNS)
def test_bad_checkpoint_is_one_line(toy_run, others, tmp_path, capsys, case, command):
    run = _copy(toy_run, tmp_path)
    _bad_checkpoint(case, run, others)
    capsys.readouterr()
    before = (run / "metrics.jsonl").read_bytes()
    args = ["eval", str(run), "--episodes", "1"] if command == "eval" else ["train", "--resume", str(run),
                                                                           "--iterations", "4", "--no-progress"]
    assert main(args) == 2
    err = _one_line_error(capsys)
    assert str(run / "checkpoint.pt") in err and {**CHECKPOINT_CASES, **RESUME_ONLY}[case] in err, err
    assert (run / "metrics.jsonl").read_bytes() == before


def _edit_json(path: Path, change) -> None:
    path.write_text(change(path.read_text()))


RUN_FILE_CASES = {  # case -> (file, how to spoil it, what the line says)
    "config truncated": ("config.json", lambda t: t[: len(t) // 2], "invalid JSON"),
    "config empty": ("config.json", lambda t: "", "invalid JSON"),
    "config binary": ("config.json", None, "not a text file"),
    "config a list": ("config.json", lambda t: "[1, 2]", "expected a JSON object, got list"),
    "config num_envs a string": ("config.json", lambda t: t.replace('"num_envs": 8', '"num_envs": "abc"'),
                                 "bad config value num_envs='abc'"),
    "config ppo a number": ("config.json", lambda t: json.dumps({**json.loads(t), "ppo": 3}),
                            "bad config value ppo=3: expected a section"),
    "config method unknown": ("config.json", lambda t: t.replace('"method": "ppo"', '"method": "banana"'),
                              "bad config value method='banana'"),
    "config hidden sizes a string": ("config.json", lambda t: json.dumps(
        {**json.loads(t), "policy": {**json.loads(t)["policy"], "actor_hidden": "abc"}}), "actor_hidden"),
    "run truncated": ("run.json", lambda t: t[:5], "invalid JSON"),
    "run a string": ("run.json", lambda t: '"toy"', "expected a JSON object, got str"),
    "run other task": ("run.json", lambda t: t.replace('"toy"', '"open_scissors"'), "does not match"),
    "run demos a number": ("run.json", lambda t: json.dumps({**json.loads(t), "demos": 5}),
                           "demos must be a path or null"),
    "run task_config a string": ("run.json", lambda t: json.dumps({**json.loads(t), "task_config": "physics"}),
                                 "task_config must be a table"),
}


@pytest.mark.parametrize("command", ["eval", "train --resume"])
@pytest.mark.parametrize("case", sorted(RUN_FILE_CASES))
def test_bad_run_file_is_one_line(toy_run, tmp_path, capsys, case, command):
    run = _copy(toy_run, tmp_path)
    name, change, says = RUN_FILE_CASES[case]
    if change is None:
        (run / name).write_bytes(b"\xff\xfe\x00garbage")
    else:
        _edit_json(run / name, change)
    capsys.readouterr()
    args = ["eval", str(run), "--episodes", "1"] if command == "eval" else ["train", "--resume", str(run),
                                                                           "--no-progress"]
    assert main(args) == 2
    err = _one_line_error(capsys)
    assert str(run / name) in err and says in err, err


def test_checkpoint_holds_only_safe_types(toy_run):
    """Every leaf of a checkpoint is a tensor or a plain value: weights_only loading needs no allow-list."""
    raw = torch.load(toy_run / "checkpoint.pt", weights_only=True)

    def leaves(v):
        if isinstance(v, dict):
            for x in v.values():
                yield from leaves(x)
        elif isinstance(v, list | tuple):
            for x in v:
                yield from leaves(x)
        else:
            yield v

    kinds = {type(v) for v in leaves(raw)}
    assert kinds <= {torch.Tensor, int, float, str, bool, type(None)}, kinds
    state = runio.load_checkpoint(toy_run / "checkpoint.pt")
    assert isinstance(state["rng"]["numpy"][1], np.ndarray)  # numpy arrays come back as arrays


def test_pack_round_trip():
    value = {"a": np.arange(4, dtype=np.uint32), "b": (np.float64(1.5), [np.zeros((2, 3))]), "c": None}
    back = runio.unpack(runio.pack(value))
    assert back["a"].dtype == np.uint32 and back["a"].tolist() == [0, 1, 2, 3]
    assert back["b"][0] == 1.5 and type(back["b"][0]) is float and back["b"][1][0].shape == (2, 3)
    assert back["c"] is None


def test_a_run_keeps_the_task_config_it_started_with(tmp_path):
    """run.json stores the env's resolved task config; resume, eval and the console's renders build the env
    from it, so a run goes on in the physics it was trained in after a physics set or a default changes
    (here: a run whose stored base_wrench_gain is 0.5, which no set gives today)."""
    import dataclasses

    import dexteach
    from dexteach.envs.vec import make_env, run_env_kwargs
    from dexteach.rl.run import load_run

    run = tmp_path / "run"
    args = _train_args("open_scissors", run, 2)
    args.insert(args.index("max_episode_steps=10") + 1, "physics=reference")
    r = _cli(*args)
    assert r.returncode == 0, r.stderr
    stored = json.loads((run / "run.json").read_text())["task_config"]
    fresh = dataclasses.asdict(dexteach.make_vec("open_scissors", 1, physics="reference", max_episode_steps=10).cfg)
    assert stored == json.loads(json.dumps(fresh)) and stored["base_wrench_gain"] == pytest.approx(1 / 6)
    _edit_json(run / "run.json", lambda t: json.dumps({**json.loads(t), "task_config": {
        **json.loads(t)["task_config"], "base_wrench_gain": 0.5}}))
    cfg, info = load_run(run)
    env = make_env("open_scissors", 1, **run_env_kwargs("open_scissors", cfg.env_kwargs, info.get("task_config")))
    assert env.cfg.base_wrench_gain == 0.5 and env.force_scale == pytest.approx(833.33 / 2, rel=1e-4)
    r = _cli("train", "--resume", str(run), "--iterations", "4", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert json.loads((run / "run.json").read_text())["task_config"]["base_wrench_gain"] == 0.5  # kept
    assert _cli("eval", str(run), "--episodes", "1").returncode == 0


def test_a_run_from_before_stored_configs_resumes_in_the_physics_and_scissors_of_its_day(tmp_path):
    """A run.json without ``task_config`` (every run begun before 2026-12-23) was trained under that day's
    defaults, ``physics=dexteach`` and our earlier scissors: resume, eval and the env builder keep those (an
    override the run set stays), and the resumed run stores that config, not today's defaults."""
    from dexteach.envs.vec import make_env, run_env_kwargs
    from dexteach.rl.run import load_run

    run = tmp_path / "run"
    assert _cli(*_train_args("open_scissors", run, 2)).returncode == 0
    assert json.loads((run / "run.json").read_text())["task_config"]["physics"] == "reference"  # today's
    _edit_json(run / "run.json", lambda t: json.dumps({k: v for k, v in json.loads(t).items() if k != "task_config"}))
    cfg, info = load_run(run)
    env = make_env("open_scissors", 1, **run_env_kwargs("open_scissors", cfg.env_kwargs, info.get("task_config")))
    assert (env.cfg.physics, env.cfg.scissors_geometry, env.cfg.base_wrench_gain) == ("dexteach", "dexteach", 1.0)
    assert env.cfg.max_episode_steps == 10  # the run's own override
    door = make_env("close_door", 1, **run_env_kwargs("close_door", {"physics": "reference"}, None))
    assert door.cfg.physics == "reference" and not hasattr(door.cfg, "scissors_geometry")  # an override wins
    r = _cli("train", "--resume", str(run), "--iterations", "4", "--no-progress")
    assert r.returncode == 0, r.stderr
    kept = json.loads((run / "run.json").read_text())["task_config"]
    assert (kept["physics"], kept["scissors_geometry"], kept["door_density"] if "door_density" in kept else None,
            kept["scissors_mass"]) == ("dexteach", "dexteach", None, pytest.approx(0.114, abs=1e-3))
    assert _cli("eval", str(run), "--episodes", "1").returncode == 0


def test_the_consoles_policy_strip_renders_a_run_in_its_stored_physics(tmp_path):
    """`render_strip` (the console's "what the policy does" strip) builds the run's env the same way: from the
    task config run.json stores; a PNG of envs x frames comes back."""
    from dexteach.console.snapshots import SnapshotConfig, render_strip
    from dexteach.errors import DexteachError

    run = tmp_path / "run"
    args = _train_args("open_scissors", run, 2)
    args.insert(args.index("max_episode_steps=10") + 1, "physics=reference")
    assert _cli(*args).returncode == 0
    config = json.loads((run / "config.json").read_text())
    png, info = render_strip(run, config, SnapshotConfig(envs=2, frames=2, width=64, height=48))
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and info
    _edit_json(run / "run.json", lambda t: json.dumps({**json.loads(t), "task_config": "x"}))
    with pytest.raises(DexteachError, match="task_config must be a table"):
        render_strip(run, config, SnapshotConfig(envs=1, frames=2, width=64, height=48))
