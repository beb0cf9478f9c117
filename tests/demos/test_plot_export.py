import dataclasses
import json

import h5py
import numpy as np

from dexteach.demos import DemoDataset
from dexteach.demos.export import export_robomimic
from dexteach.demos.plot import action_pca, plot_action_pca
from dexteach.filters import FilterConfig


def noisy_dataset(factory):
    eps = []
    for i in range(3):
        ep = factory(t=60, seed=i)
        t = np.linspace(0, 1, 60)[:, None]
        raw = np.clip(np.sin(2 * np.pi * (t + 0.2 * i)) * np.linspace(0.2, 1, 52), -1, 1)
        raw[::7] += 0.8  # spikes
        eps.append(dataclasses.replace(ep, actions=raw, actions_raw=raw))
    return DemoDataset(eps, "swing_cup").filtered(FilterConfig(epsilon=0.3, k=6))


def test_fig4_pca_and_png(tmp_path, episode_factory):
    ds = noisy_dataset(episode_factory)
    raw, filt = action_pca(ds)
    assert len(raw) == 3 and raw[0].shape == (60,)
    # the filter removes the spikes: the filtered PC-1 curve is smoother than the raw one
    assert np.abs(np.diff(filt[0])).mean() < 0.7 * np.abs(np.diff(raw[0])).mean()
    path = plot_action_pca(ds, tmp_path / "fig4.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000


def test_robomimic_export(tmp_path, episode_factory):
    ds = DemoDataset([episode_factory(t=10 + i, seed=i) for i in range(5)], "door_close", config={"a": 1})
    path = export_robomimic(ds, tmp_path / "rm.hdf5", valid_fraction=0.2)
    with h5py.File(path) as f:
        assert f["data"].attrs["total"] == sum(10 + i for i in range(5))
        assert json.loads(f["data"].attrs["env_args"])["env_name"] == "door_close"
        g = f["data/demo_2"]
        assert g.attrs["num_samples"] == 12 and g["states"].shape == (12, 5) and g["obs/flat"].shape == (12, 7)
        assert np.array_equal(g["next_obs/flat"][()], ds.episodes[2].obs[1:])
        assert g["dones"][-1] == 1 and g["dones"][:-1].sum() == 0
        train, valid = [f[f"mask/{k}"][()].astype(str).tolist() for k in ("train", "valid")]
        assert len(valid) == 1 and sorted(train + valid) == [f"demo_{i}" for i in range(5)]

