import json

import h5py
import numpy as np
import pytest

from dexteach.demos import DemoDataset, Episode, EpisodeBuilder, load_demos, save_demos
from dexteach.demos.dataset import export_minari
from dexteach.demos.episode import ARRAYS
from dexteach.demos.hand import HandFrame, HandPose
from dexteach.errors import DexteachError
from dexteach.filters import FilterConfig


def make_dataset(factory, n=3):
    eps = [factory(t=20 + 5 * i, seed=i, split=8 + i) for i in range(n)]
    return DemoDataset(eps, "swing_cup", ("reach", "swing"), {"dt": 1 / 60}, "thesis-bend", "abc123",
                       FilterConfig().to_dict())


def test_round_trip_every_array_equal(tmp_path, episode_factory):
    ds = make_dataset(episode_factory)
    path = save_demos(ds, tmp_path / "demos.hdf5")
    assert not list(tmp_path.glob(".*tmp"))  # the temp file was renamed away
    back = load_demos(path, expect_task="swing_cup")
    assert back.metadata() == ds.metadata()
    for a, b in zip(ds.episodes, back.episodes, strict=True):
        for name in ARRAYS:
            x, y = getattr(a, name), getattr(b, name)
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), name
        assert a.attrs() == b.attrs()
    with h5py.File(path) as f:  # Minari main_data.hdf5 layout
        g = f["episode_1"]
        assert g.attrs["id"] == 1 and g.attrs["total_steps"] == 25
        assert g["observations"].shape == (26, 7) and g["infos/hand_joints"].shape == (25, 2, 26, 3)


def test_arrays_and_subtask_split(episode_factory):
    ds = make_dataset(episode_factory)
    obs, act = ds.arrays()
    assert obs.dtype == np.float32 and act.dtype == np.float32
    assert obs.shape == (20 + 25 + 30, 7) and act.shape == (75, 52)
    assert np.array_equal(obs[:20], ds.episodes[0].obs[:-1])
    o0, a0 = ds.arrays(subtask=0)
    assert o0.shape[0] == 8 + 9 + 10
    assert np.array_equal(ds.arrays(subtask=1, filtered=False)[1][:12], ds.episodes[0].actions_raw[8:])
    segs = ds.subtask_segments(1)
    assert [(s.index, s.start, s.stop) for s in segs] == [(0, 8, 20), (1, 9, 25), (2, 10, 30)]
    assert all(np.shares_memory(s.obs, s.episode.obs) and np.shares_memory(s.actions, s.episode.actions) for s in segs)
    want = [ep.rewards[ep.subtask == 1].sum(dtype=np.float64) for ep in ds.episodes]
    assert np.allclose(ds.subtask_returns(1), want)
    assert ds.subtask_lengths(0).tolist() == [8, 9, 10]
    assert ds.subtask_returns(5).shape == (0,)


def test_filtered_dataset_keeps_raw(episode_factory, tmp_path):
    ds = make_dataset(episode_factory)
    f = ds.filtered(FilterConfig(a_threshold=0.5, epsilon=0.3, k=4))
    ep0, fe0 = ds.episodes[0], f.episodes[0]
    assert fe0.actions_raw is ep0.actions_raw and not np.array_equal(fe0.actions, fe0.actions_raw)
    assert (np.abs(fe0.actions) >= 0.0).all() and f.filter_params["a_threshold"] == 0.5
    back = load_demos(save_demos(f, tmp_path / "f.hdf5"))
    assert back.filter_params["k"] == 4 and np.array_equal(back.episodes[0].actions, fe0.actions)


def test_bad_files_give_one_clear_error(tmp_path, episode_factory):
    with pytest.raises(DexteachError, match="not found"):
        load_demos(tmp_path / "missing.hdf5")
    path = save_demos(make_dataset(episode_factory), tmp_path / "d.hdf5")
    with pytest.raises(DexteachError, match="expected 'door_close'"):
        load_demos(path, expect_task="door_close")
    data = path.read_bytes()
    (tmp_path / "trunc.hdf5").write_bytes(data[: len(data) // 2])
    with pytest.raises(DexteachError, match="truncated or corrupt"):
        load_demos(tmp_path / "trunc.hdf5")
    (tmp_path / "junk.hdf5").write_bytes(b"not an hdf5 file at all")
    with pytest.raises(DexteachError, match="truncated or corrupt"):
        load_demos(tmp_path / "junk.hdf5")
    with h5py.File(tmp_path / "other.hdf5", "w") as f:
        f.create_dataset("x", data=[1, 2])
    with pytest.raises(DexteachError, match="not a dexteach demo file"):
        load_demos(tmp_path / "other.hdf5")


def test_episode_validation(episode_factory):
    ep = episode_factory()
    with pytest.raises(DexteachError, match="obs has 20 rows, expected 21"):
        Episode(**{**{k: getattr(ep, k) for k in ARRAYS}, "obs": ep.obs[:-1]})
    bad = ep.actions.copy()
    bad[0, 0] = np.nan
    with pytest.raises(DexteachError, match="NaN"):
        ep.with_actions(bad)
    with pytest.raises(DexteachError, match="dims"):
        DemoDataset([ep, episode_factory(obs_dim=8)], "t")


def test_episode_builder():
    b = EpisodeBuilder(np.zeros(4), np.zeros(3))
    pose = HandPose("right", np.ones((26, 3)), np.ones(26, bool), np.r_[0, 0, 0, 1, 0, 0, 0])
    for i in range(5):
        b.add_step(np.full(52, 0.1 * i), np.full(4, i + 1.0), reward=1.0, next_state=np.full(3, i),
                   subtask=int(i >= 2), hand_frame=HandFrame(i / 60, pose, None), truncated=i == 4)
    ep = b.finish(teacher="bob", seed=3)
    assert ep.num_steps == 5 and ep.obs.shape == (6, 4) and ep.states.shape == (6, 3)
    assert np.array_equal(ep.actions, ep.actions_raw) and ep.truncations[-1] and ep.subtask.tolist() == [0, 0, 1, 1, 1]
    assert np.isnan(ep.hand_joints[:, 1]).all() and not ep.hand_valid[:, 1].any()  # no left hand: NaN, invalid
    assert ep.hand_valid[:, 0].all()


def test_export_minari_loads(tmp_path, monkeypatch, episode_factory):
    import minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    ds = make_dataset(episode_factory, n=2)
    export_minari(ds, "dexteach/swing_cup/test-v0")
    loaded = minari.load_dataset("dexteach/swing_cup/test-v0")
    assert loaded.total_episodes == 2 and loaded.total_steps == 45
    eps = list(loaded.iterate_episodes())
    assert np.array_equal(eps[1].observations, ds.episodes[1].obs)
    assert np.array_equal(eps[0].actions, ds.episodes[0].actions)
    assert np.array_equal(eps[0].infos["subtask"], ds.episodes[0].subtask)
    main = tmp_path / "minari" / "dexteach" / "swing_cup" / "test-v0" / "data" / "main_data.hdf5"
    assert json.loads(h5py.File(main).attrs["dexteach"])["task"] == "swing_cup"
    assert load_demos(main).num_episodes == 2


def test_filtered_true_on_never_filtered_demos_raises(episode_factory):
    ds = DemoDataset([episode_factory(seed=0), episode_factory(seed=1)], "swing_cup", ("reach", "swing"))
    with pytest.raises(DexteachError, match="never filtered"):
        ds.arrays()
    raw = ds.arrays(filtered=False)[1]
    assert np.array_equal(raw[:20], ds.episodes[0].actions_raw)
    f = ds.filtered(FilterConfig())
    assert f.filter_params["method"] == "thesis" and not np.array_equal(f.arrays()[1], raw)
    assert 0.0 < f.changed_share() < 1.0
    none = ds.filtered(FilterConfig(method="none"))  # the explicit choice not to filter is recorded
    assert none.filter_params["method"] == "none" and none.changed_share() == 0.0
    assert np.array_equal(none.arrays()[1], raw)
    twice = f.filtered(FilterConfig(epsilon=0.5))  # always from actions_raw: filters do not compound
    assert np.array_equal(twice.arrays()[1], ds.filtered(FilterConfig(epsilon=0.5)).arrays()[1])


def test_select_episodes_in_order_and_bad_index(episode_factory):
    ds = make_dataset(episode_factory)
    sub = ds.select([2, 0])
    assert sub.num_episodes == 2 and sub.episodes[0] is ds.episodes[2] and sub.episodes[1] is ds.episodes[0]
    assert sub.filter_params == ds.filter_params and sub.task == ds.task
    with pytest.raises(DexteachError, match=r"episode index 3 out of range: the demos have 3 episode\(s\) \(0..2\)"):
        ds.select([0, 3])


def test_completes_flags_every_demo_in_order_and_feeds_human_completion(episode_factory, tmp_path):
    from dexteach.rl.demos import ConcatDemos, human_completion

    # demo 1 never leaves the reach (split past its end): 2 of 3 complete subtask 0, none completes subtask 1
    eps = [episode_factory(t=20, seed=0, split=8), episode_factory(t=20, seed=1, split=25),
           episode_factory(t=20, seed=2, split=0)]
    ds = DemoDataset(eps, "swing_cup", ("reach", "swing"), {"dt": 1 / 60}, "thesis-bend", "abc123", None)
    back = load_demos(save_demos(ds, tmp_path / "d.hdf5"))
    assert back.completes(0).tolist() == [True, False, True] and back.completes(1).tolist() == [False] * 3
    assert back.subtask_lengths(1).size == 2  # per demo *containing* the subtask: not a per-demo flag
    assert human_completion(back, 0) == pytest.approx(2 / 3)
    assert human_completion(ConcatDemos([back, back.select([1])]), 0) == pytest.approx(2 / 4)
