"""``dexteach train``'s flags are generated from `TrainConfig` (issue 12): every field is a flag with its
docstring as help, ``--preset`` sets the defaults they override, ``--cfg`` is a shorthand for the same fields, and
``--resume`` refuses every flag it keeps, also one given at its default value."""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
import sys
import typing

import pytest

import dexteach
from dexteach.cli import main
from dexteach.commands.train import TrainCmd, config_flags
from dexteach.rl.config import TrainConfig

DEXTEACH = [sys.executable, "-m", "dexteach.cli"]
TOY = ["train", "--task", "toy", "--preset", "small", "--num-envs", "8", "--iterations", "2", "--no-progress",
       "--no-tensorboard"]
NESTED = ["--ppo.learning-rate", "0.0002", "--bc.epochs", "2", "--stuck.window", "7", "--filter", "none",
          "--on-missing-demos", "continue", "--policy.actor-hidden", "32", "16", "--curriculum.weight", "0.6",
          "--ppo.value-clip", "0.3", "--torch-threads", "1"]
SAME_AS_CFG = ["ppo.learning_rate=0.0002", "bc.epochs=2", "stuck.window=7", "filter.method=none",
               "curriculum.on_missing_demos=continue", "policy.actor_hidden=[32,16]", "curriculum.weight=[0.6]",
               "ppo.value_clip=0.3", "torch_threads=1"]


def _fields(cls: type = TrainConfig, prefix: str = ""):
    """(dotted key, docstring) of every leaf field the CLI offers (env_kwargs is --env / --backend)."""
    from tyro._docstrings import get_field_docstring

    for f in dataclasses.fields(cls):
        hint = typing.get_type_hints(cls)[f.name]
        if dataclasses.is_dataclass(hint):
            yield from _fields(hint, prefix + f.name + ".")
        elif f.name != "env_kwargs":
            yield prefix + f.name, get_field_docstring(cls, f.name, ())


def _help(*args: str) -> str:
    r = subprocess.run([*DEXTEACH, "train", *args, "--help"], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "COLUMNS": "100"})
    assert r.returncode == 0, r.stderr
    return " ".join(re.sub(r"[│╭╮╰╯─]", " ", r.stdout).split())  # the box and the line wraps removed


def test_help_lists_every_config_field_with_its_docstring():
    text = _help()
    keys = list(_fields())
    assert len(keys) > 50 and {"ppo.learning_rate", "bc.epochs", "stuck.window", "filter.k"} <= dict(keys).keys()
    for key, doc in keys:
        flag = "--" + key.replace("_", "-")
        assert f"{flag} " in text or f"{flag}, " in text, flag
        assert " ".join(doc.split())[:40] in text, (key, doc)
    for spelling in ("--seed", "--iterations", "--num-envs", "--filter {thesis,none}", "--on-missing-demos",
                     "--no-progress", "--no-tensorboard", "--cfg", "--env"):
        assert spelling in text
    assert "Shorthand for the config flags" in text


def test_preset_small_help_shows_the_small_defaults():
    thesis, small = _help(), _help("--preset", "small")
    for text, envs, lr, hidden in ((thesis, 512, "0.0003", "1024 1024 512"), (small, 64, "0.0001", "256 256 128")):
        assert re.search(rf"--num-envs INT Parallel envs\. \(default: {envs}\)", text)
        assert re.search(rf"--ppo\.learning-rate FLOAT .*?\(default: {lr}\)", text)
        assert f"(default: {hidden})" in text


def test_nested_flags_and_cfg_shorthand_give_the_same_config(tmp_path, capsys):
    assert main([*TOY, "--method", "ppo", *NESTED, "--out", str(tmp_path / "flags")]) == 0
    assert main([*TOY, "--method", "ppo", "--cfg", *SAME_AS_CFG, "--out", str(tmp_path / "cfg")]) == 0
    flags, cfg = (json.loads((tmp_path / d / "config.json").read_text()) for d in ("flags", "cfg"))
    assert flags == cfg
    assert flags["ppo"]["learning_rate"] == 2e-4 and flags["bc"]["epochs"] == 2 and flags["stuck"]["window"] == 7
    assert flags["filter"]["method"] == "none" and flags["curriculum"]["on_missing_demos"] == "continue"
    assert flags["policy"]["actor_hidden"] == [32, 16] and flags["policy"]["critic_hidden"] == [256, 256, 128]
    assert flags["ppo"]["schedule"] == "fixed" and flags["num_envs"] == 8  # the rest: the small preset
    assert flags["log"]["progress"] is False and flags["log"]["tensorboard"] is False


def test_nested_flags_reach_a_real_task_in_a_subprocess(tmp_path):
    task = sorted(dexteach.TASKS)[0]
    out = tmp_path / "run"
    r = subprocess.run([*DEXTEACH, "train", "--task", task, "--method", "ppo", "--preset", "small", "--num-envs",
                        "4", "--iterations", "1", "--ppo.num-steps", "4", "--ppo.num-minibatches", "2",
                        "--policy.actor-hidden", "32", "--policy.critic-hidden", "32", "--torch-threads", "1",
                        "--backend", "c", "--env", "nthread=1", "max_episode_steps=10", "--no-progress",
                        "--no-tensorboard", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    cfg = json.loads((out / "config.json").read_text())
    assert (cfg["ppo"]["num_steps"], cfg["ppo"]["num_minibatches"], cfg["policy"]["actor_hidden"]) == (4, 2, [32])
    assert cfg["env_kwargs"] == {"preset": "default", "backend": "c", "nthread": 1, "max_episode_steps": 10}


@pytest.mark.parametrize("flag,value,message", [
    ("--ppo.gamma", "2", "bad config value ppo.gamma=2.0: expected a finite float in (0, 1]"),
    ("--stuck.window", "0", "bad config value stuck.window=0: expected an int >= 1"),
    ("--ppo.learning-rate", "nan", "bad config value ppo.learning_rate=nan"),
    ("--curriculum.weight", "1.5", "bad config value curriculum.weight=(1.5,)"),
    ("--ppo.lr-min", "0.1", "bad config value ppo.lr_min=0.1: expected a float <= ppo.lr_max (0.01)"),
    ("--ppo.num-minibatches", "100", "in [1, 64]"),  # 8 envs x 8 steps
])
def test_bad_flag_value_is_one_line(flag, value, message, tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*TOY, flag, value, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dexteach train: error: ") and message in err[0]
    assert not out.exists()


def test_a_field_given_as_flag_and_in_cfg_is_refused(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*TOY, "--bc.epochs", "2", "--cfg", "bc.epochs=3", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--bc.epochs and --cfg bc.epochs=3" in err[0]
    assert main([*TOY, "--no-progress", "--cfg", "log.progress=false", "--out", str(out)]) == 2
    assert "--no-progress and --cfg log.progress=false" in capsys.readouterr().err
    assert not out.exists()


def test_config_flags_cover_aliases_and_negations():
    flags = config_flags()
    assert flags["--ppo.learning-rate"] == "ppo.learning_rate" and flags["--seed"] == "seed"
    assert flags["--filter"] == flags["--filter.method"] == "filter.method"
    assert flags["--no-progress"] == flags["--log.no-progress"] == "log.progress"
    assert flags["--on-missing-demos"] == "curriculum.on_missing_demos"
    assert flags["--policy.no-orthogonal-init"] == "policy.orthogonal_init"
    assert set(flags.values()) == {k for k, _ in _fields()}


def test_task_is_required_without_resume(capsys):
    assert main(["train", "--preset", "small", "--seed", "1"]) == 2
    assert "--task is required" in capsys.readouterr().err


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("run") / "run"
    assert main([*TOY, "--method", "ppo", "--cfg", "torch_threads=1", "--out", str(run)]) == 0
    return run


@pytest.mark.parametrize("extra", [
    ["--seed", "0"], ["--preset", "thesis"], ["--ppo.gamma", "0.96"], ["--filter", "thesis"], ["--num_envs", "8"],
    ["--on-missing-demos", "wait"], ["--log.save-interval", "50"], ["--env", "a=1"], ["--backend", "c"],
    ["--method=ppo"], ["--task", "toy"], ["--cfg", "bc.epochs=10"], ["--force"], ["--out", "x"],
])
def test_resume_refuses_a_kept_flag_even_at_its_default(toy_run, extra, capsys):
    before = (toy_run / "metrics.jsonl").read_bytes()
    assert main(["train", "--resume", str(toy_run), "--iterations", "3", "--no-progress", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    flag = extra[0].split("=")[0].replace("_", "-")
    assert len(err) == 1 and f"drop {flag} (only --iterations" in err[0]
    assert (toy_run / "metrics.jsonl").read_bytes() == before


def test_resume_takes_iterations_progress_and_the_same_device(toy_run, capsys):
    assert main(["train", "--resume", str(toy_run), "--iterations", "3", "--no-progress", "--no-tensorboard",
                 "--device", "cpu"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["iteration"] == 3
    cfg = json.loads((toy_run / "config.json").read_text())
    assert cfg["iterations"] == 3 and cfg["num_envs"] == 8 and cfg["ppo"]["schedule"] == "fixed"


def test_from_args_records_the_given_flags():
    cmd = TrainCmd.from_args(["--task", "toy", "--preset=small", "--ppo.lam=0.9", "--num_envs", "4"], "t")
    assert cmd.given == ("--task", "--preset", "--ppo.lam", "--num-envs")
    assert cmd.config.ppo.lam == 0.9 and cmd.config.num_envs == 4 and cmd.config.policy.actor_hidden == (256,) * 2 \
        + (128,)


def test_plot_command_lives_in_its_own_module(toy_run, tmp_path, capsys):
    from dexteach.cli import COMMANDS

    assert COMMANDS["plot"] == "dexteach.commands.plot:PlotCmd"
    out = tmp_path / "curve.png"
    assert main(["plot", str(toy_run), "--out", str(out), "--metric", "steps_per_s"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"wrote {out}" in capsys.readouterr().out
