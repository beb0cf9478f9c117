"""Recording loop: replayed hand frames -> sim -> HDF5 round trip; exact state replay; tracking loss holds."""

import numpy as np
import pytest
import torch

from dexteach.demos import load_demos, save_demos
from dexteach.demos.episode import ARRAYS
from dexteach.demos.record import Recorder, StateCodec, make_dataset, record_episode
from dexteach.demos.replay import replay_episode
from dexteach.demos.sources import ReplaySource, Sampler, open_close, save_npz

torch.set_num_threads(1)


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


@pytest.fixture(scope="module")
def task():
    from dexteach.tasks import make_vec

    return make_vec("swing_cup", 1, nthread=1)


def _record_from_npz(task, path, steps=40):
    clock = Clock()
    src = ReplaySource(path, clock=clock)
    src.open()
    sampler = Sampler(src, clock=clock)

    def frames(view, step):  # drive the replay clock at 60 Hz (no thread, deterministic)
        clock.t = step / 60.0 + 1e-6
        src.publish(src.poll())
        return sampler.sample()

    rec = Recorder(task, "thesis", max_steps=steps)
    return rec, record_episode(rec, frames, seed=0, source="replay")


def test_replayed_frames_round_trip_hdf5(task, tmp_path):
    path = save_npz(tmp_path / "hands.npz", [open_close(i / 60.0) for i in range(40)])
    rec, ep = _record_from_npz(task, path)
    assert ep.num_steps == 40 and ep.states.shape == (41, StateCodec(task).size)
    assert np.array_equal(ep.actions, ep.actions_raw) and np.isfinite(ep.actions).all()
    assert ep.hand_valid.all() and np.abs(ep.actions).max() <= 1.0
    out = save_demos(make_dataset(task, [ep], rec.retargeter), tmp_path / "d.hdf5")
    back = load_demos(out, expect_task="swing_cup")
    assert back.retargeter == "thesis-bend" and "git_commit" in back.metadata()
    for name in ARRAYS:
        a, b = getattr(ep, name), getattr(back.episodes[0], name)
        assert np.array_equal(a, b, equal_nan=True), name


def test_exact_state_replay_and_action_replay(task, tmp_path):
    path = save_npz(tmp_path / "hands.npz", [open_close(i / 60.0) for i in range(30)])
    rec, ep = _record_from_npz(task, path, steps=30)
    ds = make_dataset(task, [ep], rec.retargeter)
    r = replay_episode(ds, 0, "states", task=task)
    assert r.max_obs_err == 0.0 and r.max_state_err == 0.0
    assert np.allclose(r.rewards, ep.rewards)
    noisy = ds.filtered()  # filtered actions replayed open loop drift away from the recording
    assert replay_episode(noisy, 0, "actions", task=task).max_obs_err > 0.0
    assert replay_episode(noisy, 0, "states", task=task).max_obs_err == 0.0  # states replay sends actions_raw


def test_tracking_loss_holds_last_targets(task):
    rec = Recorder(task, "signed", max_steps=20)
    lost = range(8, 14)
    ep = record_episode(rec, lambda v, s: None if s in lost else open_close(s / 60.0, period_s=0.5))
    assert ep.extra["lost_steps"] == [6, 6]
    assert not ep.hand_valid[8:14].any() and ep.hand_valid[:8].all()
    assert np.isfinite(ep.hand_joints[8:14]).all()  # a held pose, not NaN / zero
    fingers = np.r_[6:26, 32:52]
    assert np.array_equal(ep.actions[8:14][:, fingers], np.repeat(ep.actions[7:8][:, fingers], 6, axis=0))
