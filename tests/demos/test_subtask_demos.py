"""Demos know their task config; demos of one subtask from a saved state (Algorithm 1, lines 3-6); hold lengths.

Everything runs through `dexteach demos synth|record` (the CLI entry point, in process) on the real tasks.
"""

import json

import h5py
import numpy as np
import pytest
import torch

from dexteach.cli import main
from dexteach.demos import load_demos
from dexteach.tasks import TASKS

torch.set_num_threads(1)


def synth(*args: str) -> None:
    assert main(["demos", "synth", *args]) == 0


def test_task_config_stored_with_env_overrides(tmp_path, capsys):
    out = tmp_path / "b.hdf5"
    synth("--task", "open_scissors", "--count", "1", "--env", "reward=bidexhands", "--hold-steps", "0", "--out",
          str(out))
    with h5py.File(out, "r") as f:
        meta = json.loads(f.attrs["dexteach"])
    assert meta["task_config"]["reward"] == "bidexhands"
    assert meta["task_config"]["clip_obs"] == 5.0 and "obs_layout" in meta["task_config"]  # the full config
    ds = load_demos(out)
    assert ds.task_config["reward"] == "bidexhands" and ds.config["env_overrides"] == {"reward": "bidexhands"}
    capsys.readouterr()
    assert main(["demos", "info", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["task_config"]["reward"] == "bidexhands"
    assert ds.filtered().task_config == ds.task_config  # a filtered copy keeps it
    # the stored rewards are those of the bidexhands reward: a state replay under the stored config matches them
    from dexteach.demos.replay import replay_episode

    rep = replay_episode(ds, 0, "states")
    assert np.allclose(rep.rewards, ds.episodes[0].rewards, atol=1e-4)


def test_record_env_override_and_default_config(tmp_path):
    out = tmp_path / "r.hdf5"
    assert main(["demos", "record", "--task", "swing_cup", "--source", "scripted", "--max-steps", "8",
                 "--no-viewer", "--env", "reward=bidexhands", "--retargeter", "thesis-literal", "--out", str(out)]) == 0
    assert load_demos(out).task_config["reward"] == "bidexhands"
    assert load_demos(out).retargeter == "thesis-literal"  # the old WRJ1 reading stays reachable from the CLI
    plain = tmp_path / "p.hdf5"
    assert main(["demos", "record", "--task", "swing_cup", "--source", "scripted", "--max-steps", "8",
                 "--no-viewer", "--out", str(plain)]) == 0
    assert load_demos(plain).task_config["reward"] == "thesis"
    # a live-source recording of one subtask from a demo step: labels and start state
    part = tmp_path / "part.hdf5"
    assert main(["demos", "record", "--task", "swing_cup", "--source", "scripted", "--max-steps", "6",
                 "--no-viewer", "--subtask", "manipulation", "--from-state", f"{plain}:0:5", "--out", str(part)]) == 0
    src, ep = load_demos(plain).episodes[0], load_demos(part).episodes[0]
    assert (ep.subtask == 1).all() and ep.num_steps == 6 and ep.extra["start_state"] == "p.hdf5:0:5"
    assert np.array_equal(ep.states[0][:100], src.states[5][:100]) and np.array_equal(ep.obs[0], src.obs[5])


@pytest.mark.parametrize("argv", [
    ["--env", "reward=banana"], ["--env", "no_such_key=1"], ["--env", "reward"], ["--subtask", "fly"],
    ["--from-state", "missing.hdf5:0:3"], ["--from-state", "nowhere"], ["--hold-steps", "-1"],
])
def test_bad_subtask_and_state_flags_one_line(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["demos", "synth", "--task", "open_scissors", "--count", "1", "--out", "x.hdf5", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("dexteach demos synth: error:") and "\n" not in err
    assert not (tmp_path / "x.hdf5").exists()


@pytest.mark.parametrize("task", list(TASKS))
def test_manipulation_demo_from_a_demo_step(task, tmp_path):
    from dexteach.demos.record import StateCodec
    from dexteach.tasks import make_vec

    src = tmp_path / "full.hdf5"
    synth("--task", task, "--count", "1", "--out", str(src))
    ep0 = load_demos(src).episodes[0]
    reached = np.flatnonzero(ep0.subtask == 1)
    assert reached.size, "the source demo never reached"
    k = int(reached[0]) + 1  # a state where the manipulation has begun
    out = tmp_path / "manip.hdf5"
    synth("--task", task, "--count", "2", "--subtask", "manipulation", "--from-state", f"{src}:0:{k}",
          "--out", str(out))
    ds = load_demos(out)
    codec = StateCodec(make_vec(task, 1))
    clock = codec.episode_step_index
    for ep in ds.episodes:
        assert (ep.subtask == 1).all()  # every step labelled manipulation
        rest = np.ones(codec.size, bool)
        rest[clock] = False
        assert np.array_equal(ep.states[0][rest], ep0.states[k][rest])  # the demo starts in state k ...
        assert ep.states[0][clock] == 0.0  # ... with the episode clock restarted
        assert np.allclose(ep.obs[0], ep0.obs[k], atol=1e-6)
        assert ep.extra["start_state"] == f"full.hdf5:0:{k}"
    assert ds.subtask_lengths(0).size == 0 and ds.subtask_lengths(1).size == 2


def test_reach_demo_stops_at_the_reach_predicate(tmp_path):
    full, reach = tmp_path / "full.hdf5", tmp_path / "reach.hdf5"
    synth("--task", "open_scissors", "--count", "2", "--hold-steps", "0", "--out", str(full))
    synth("--task", "open_scissors", "--count", "2", "--subtask", "reach", "--hold-steps", "4", "--out", str(reach))
    for a, b in zip(load_demos(full).episodes, load_demos(reach).episodes, strict=True):
        first = int(np.flatnonzero(a.subtask == 1)[0])  # the step where the reach predicate first held
        assert b.num_steps == first + 1 + 4 and (b.subtask == 0).all()
        assert np.array_equal(b.actions_raw[:first + 1], a.actions_raw[:first + 1])  # same teacher, same start


def test_hold_after_success_and_run_to_end(tmp_path, capsys):
    hold, old = tmp_path / "h.hdf5", tmp_path / "o.hdf5"
    synth("--task", "open_scissors", "--count", "3", "--hold-steps", "5", "--out", str(hold))
    synth("--task", "open_scissors", "--count", "3", "--run-to-end", "--out", str(old))
    a, b = load_demos(hold).episodes, load_demos(old).episodes
    for h, o in zip(a, b, strict=True):
        if o.success.any():
            first = int(np.argmax(o.success))
            assert h.num_steps == min(first + 1 + 5, o.num_steps)  # stops 5 steps after the first success
            assert np.array_equal(h.actions_raw, o.actions_raw[:h.num_steps])
        else:
            assert h.num_steps == o.num_steps
    assert len({ep.num_steps for ep in a}) > 1  # lengths differ, as a person's do
    assert any(h.num_steps < o.num_steps for h, o in zip(a, b, strict=True))
