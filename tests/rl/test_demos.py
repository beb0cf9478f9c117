import json

import numpy as np
import pytest

from dexteach.demos.source import load_demo_source
from dexteach.errors import DexteachError
from dexteach.rl import ToyVecEnv, Trainer, save_npz, toy_demos
from dexteach.rl.demos import ArrayDemos, ConcatDemos, human_return


def test_npz_round_trip(tmp_path):
    d = toy_demos(3, max_episode_steps=20)
    save_npz(tmp_path / "d.npz", d)
    e = load_demo_source(tmp_path / "d.npz")
    assert (e.task, e.subtasks, e.num_episodes) == ("toy", ("reach", "push"), 3)
    np.testing.assert_array_equal(e.arrays()[1], d.arrays()[1])
    np.testing.assert_allclose(e.subtask_returns(1), d.subtask_returns(1))
    assert e.subtask_lengths(0).sum() + e.subtask_lengths(1).sum() == 60
    o, a = e.arrays(0)
    assert len(o) == len(a) == e.subtask_lengths(0).sum()


def test_concat_demos():
    d = toy_demos(2, max_episode_steps=10)
    c = ConcatDemos([d, d])
    assert c.num_episodes == 4 and len(c.arrays()[0]) == 40
    assert len(c.subtask_returns(0)) == 4


@pytest.mark.parametrize(
    "kwargs, msg",
    [
        ({"task": "door"}, "demos are for task 'door'"),
        ({"obs_dim": 3}, "obs_dim 3 != env obs_dim 10"),
        ({"action_dim": 5}, "action_dim 5 != env action_dim 2"),
    ],
)
def test_validation_errors_are_one_clear_line(cfg_factory, kwargs, msg):
    obs_dim, action_dim = kwargs.get("obs_dim", 10), kwargs.get("action_dim", 2)
    d = ArrayDemos(
        np.zeros((4, obs_dim)),
        np.zeros((4, action_dim)),
        np.zeros(4),
        np.zeros(4),
        task=kwargs.get("task", "toy"),
    )
    with pytest.raises(DexteachError, match=msg) as err:
        Trainer(cfg_factory("ibc-rl", 4), ToyVecEnv(4), demos=d)
    assert "\n" not in str(err.value)


def test_missing_npz_arrays(tmp_path):
    np.savez(tmp_path / "bad.npz", obs=np.zeros((2, 10)))
    with pytest.raises(DexteachError, match="lacks array"):
        load_demo_source(tmp_path / "bad.npz")
    with pytest.raises(DexteachError, match="not found"):
        load_demo_source(tmp_path / "nope.npz")


def test_toy_env_contract():
    env = ToyVecEnv(8, seed=3, max_episode_steps=5)
    obs = env.reset()
    assert obs.shape == (8, 10)
    for _ in range(5):
        obs, r, term, trunc, info = env.step(torch_zeros(8, 2))
    assert bool(trunc.all()) and not bool(term.any())
    assert set(info) >= {"final_obs", "success", "subtask_done", "reward_terms", "nan_resets"}
    assert float(r.min()) >= 0.0 and float(r.max()) <= 1.0


def torch_zeros(*shape):
    import torch

    return torch.zeros(*shape)


def _two_interleaved_demos():
    # rows alternate between demo 0 and demo 1 (as toy_demos writes them); one action component
    a0, a1 = [0.01, 0.5, 0.5, 0.5], [0.3, 0.3, 0.3, 0.3]
    act = np.array([[x] for pair in zip(a0, a1, strict=True) for x in pair])
    ep = np.tile([0, 1], 4)
    return ArrayDemos(np.arange(8)[:, None] * np.ones((8, 3)), act, np.zeros(8), ep, np.ones(8), task="toy")


def test_array_demos_filter_each_demo_in_step_order():
    from dexteach.filters import FilterConfig

    d = _two_interleaved_demos()
    f = d.filtered(FilterConfig(a_threshold=0.02, epsilon=0.1, k=2))
    # demo 0: eq 15 -> [0, .5, .5, .5]; eq 16 (2 time neighbours, means of the eq-15 output):
    # t0 mean(.5,.5)=.5 -> .5; t1 mean(0,.5)=.25 -> .25; t2, t3 mean .5 -> kept. Demo 1 is constant: unchanged.
    np.testing.assert_allclose(f.arrays()[1][0::2, 0], [0.5, 0.25, 0.5, 0.5])
    np.testing.assert_allclose(f.arrays()[1][1::2, 0], [0.3] * 4)
    np.testing.assert_array_equal(f.arrays(filtered=False)[1], d.actions_raw)
    assert f.filter_params["k"] == 2 and f.changed_share() == pytest.approx(2 / 8)  # demo 0 steps 0 and 1


def test_selector_picks_episodes_of_npz_and_hdf5_names(tmp_path):
    d = toy_demos(4, max_episode_steps=5)
    save_npz(tmp_path / "d.npz", d)
    sub = load_demo_source(f"{tmp_path / 'd.npz'}:3,1")
    assert sub.num_episodes == 2 and len(sub.arrays()[0]) == 10
    want = d.arrays()[0][d.episode == 3]
    np.testing.assert_array_equal(sub.arrays()[0][sub.episode == 0], want)  # renumbered in the given order
    np.testing.assert_allclose(sub.subtask_returns(0), d.subtask_returns(0)[[3, 1]])
    assert load_demo_source(f"{tmp_path / 'd.npz'}:0").num_episodes == 1
    odd = tmp_path / "run:7.npz"  # a real file whose name contains ':' is that file
    save_npz(odd, d)
    assert load_demo_source(odd).num_episodes == 4


@pytest.mark.parametrize(
    "suffix, msg",
    [
        (":4", r"episode index 4 out of range: the demos have 4 episode\(s\) \(0..3\)"),
        (":1-2", "bad episode selector '1-2'"),
        (":0,,1", "bad episode selector"),
        (":1,1", "repeats an index"),
        (":x", "demos not found"),
    ],
)
def test_selector_errors_are_one_line(tmp_path, suffix, msg):
    save_npz(tmp_path / "d.npz", toy_demos(4, max_episode_steps=5))
    with pytest.raises(DexteachError, match=msg) as err:
        load_demo_source(f"{tmp_path / 'd.npz'}{suffix}")
    assert "\n" not in str(err.value)


def _events(run):
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    return {e["event"]: e for x in lines for e in x.get("events", [])}


@pytest.fixture(scope="module")
def cup_demo(tmp_path_factory):
    """Two short noisy swing_cup demos recorded under the default (thesis-reward) config."""
    import torch

    from dexteach import make_vec
    from dexteach.demos import save_demos
    from dexteach.demos.record import make_dataset, record_policy_episode
    from dexteach.demos.retarget import make_retargeter

    task = make_vec("swing_cup", 1)
    eps = [record_policy_episode(task, lambda o: torch.zeros(1, 52), action_noise=0.4, seed=s, max_steps=12)
           for s in (1, 2)]
    path = tmp_path_factory.mktemp("cup") / "cup.hdf5"
    return save_demos(make_dataset(task, eps, make_retargeter("thesis")), path)


def _cli(*args):
    import os
    import subprocess
    import sys

    code = "import sys; from dexteach.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True, text=True,
                          env={**os.environ, "OMP_NUM_THREADS": "1"}, timeout=600)


def test_train_cli_rescores_filters_and_logs_the_demos(tmp_path, cup_demo):
    from dexteach.demos import load_demos
    from dexteach.demos.rescore import rescore, run_task_config
    from dexteach.rl.config import to_dict

    run = tmp_path / "run"
    res = _cli("train", "--task", "swing_cup", "--demos", f"{cup_demo}:1", "--preset", "small", "--num-envs", 4,
               "--iterations", 1, "--env", "reward=bidexhands", "--cfg", "torch_threads=1",
               "curriculum.switch_on=return", "--no-progress",
               "--no-tensorboard", "--on-missing-demos", "continue", "--out", run)
    assert res.returncode == 0, res.stderr
    ev = _events(run)
    demos = ev["demos"]
    assert demos["rescored"] == ["reward"] and demos["episodes"] == 1 and demos["pairs"] == 12
    assert demos["filter"]["method"] == "thesis" and 0 < demos["changed_share"] < 1
    # eq 14 (switch_on=return) thresholds: the bidexhands-scored returns of demo 1, not the stored thesis ones
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["filter"] == to_dict(cfg_from_json(cfg))["filter"] == demos["filter"]
    ds = load_demos(cup_demo).select([1])
    rescored = rescore(ds, run_task_config("swing_cup", {"preset": "thesis", "reward": "bidexhands"}))
    want, stored = human_return(rescored, 0, 300), human_return(ds, 0, 300)
    assert ev["thresholds"]["human_returns"] == [pytest.approx(want, rel=1e-5)]
    assert abs(want - stored) > 1.0
    # physics that differs from the recording is refused with one line, exit 2
    bad = _cli("train", "--task", "swing_cup", "--demos", cup_demo, "--preset", "small", "--num-envs", 4,
               "--iterations", 1, "--env", "substeps=3", "--no-progress", "--out", tmp_path / "bad")
    assert bad.returncode == 2 and "other physics" in bad.stderr
    last = bad.stderr.strip().splitlines()[-1]  # (an older demo file is also noted on the line before)
    assert last.startswith("dexteach train: error: ") and "other physics (substeps=2 there, 3 here)" in last


def cfg_from_json(d):
    from dexteach.rl.config import TrainConfig, from_dict

    return from_dict(TrainConfig, d)


def test_train_filter_none_is_recorded(tmp_path, cup_demo):
    from dexteach.cli import main

    run = tmp_path / "run"
    assert main(["train", "--task", "swing_cup", "--demos", str(cup_demo), "--preset", "small", "--num-envs", "4",
                 "--iterations", "1", "--filter", "none", "--cfg", "torch_threads=1", "--no-progress",
                 "--no-tensorboard", "--on-missing-demos", "continue", "--out", str(run)]) == 0
    demos = _events(run)["demos"]
    assert demos["filter"]["method"] == "none" and demos["changed_share"] == 0.0 and demos["pairs"] == 24
    assert demos["rescored"] == []
    assert json.loads((run / "config.json").read_text())["filter"]["method"] == "none"


def test_teach_cmd_add_demos_takes_a_selector(tmp_path, capsys):
    from dexteach.cli import main

    save_npz(tmp_path / "d.npz", toy_demos(2, max_episode_steps=50))
    run = tmp_path / "run"  # a real (finished) toy run dir to send to
    assert main(["train", "--task", "toy", "--method", "ppo", "--preset", "small", "--iterations", "1",
                 "--num-envs", "4", "--out", str(run), "--no-progress", "--no-tensorboard"]) == 0
    capsys.readouterr()
    from dexteach import rundir

    lock = rundir.hold_lock(run)  # as a live trainer holds it: commands go only to a live trainer
    try:
        assert main(["teach-cmd", str(run), "add-demos", f"{tmp_path / 'd.npz'}:1"]) == 0
    finally:
        lock.release()
    assert "(1 episode(s))" in capsys.readouterr().out  # the selector kept one of the two episodes
    sent = json.loads(next((run / "commands").glob("*.json")).read_text())
    assert sent["arg"].endswith("d.npz:1")
    assert main(["teach-cmd", str(run), "add-demos", f"{tmp_path / 'nope.npz'}:1"]) == 2
    assert "demo file not found" in capsys.readouterr().err
