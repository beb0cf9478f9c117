"""Exporter to robomimic HDF5 (h5py only); Minari export lives in ``dataset.py``.

robomimic layout: ``data`` (attrs ``total``, ``env_args`` JSON) with ``demo_<i>`` groups (attr ``num_samples``)
holding ``actions`` (N, A), ``states`` (N, S: the sim state *before* each action), ``rewards``, ``dones``,
``obs/flat`` (N, D) and ``next_obs/flat``; ``mask/train`` and ``mask/valid`` list demo names.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from dexteach.demos.dataset import DemoDataset
from dexteach.errors import DexteachError


def export_robomimic(dataset: DemoDataset, path: str | os.PathLike, valid_fraction: float = 0.1,
                     seed: int = 0) -> Path:
    """Write ``dataset`` as a robomimic HDF5 file; a random ``valid_fraction`` of demos goes to mask/valid."""
    import h5py

    if not 0.0 <= valid_fraction < 1.0:
        raise DexteachError(f"valid_fraction must be in [0, 1), got {valid_fraction}")
    path = Path(path)
    names = [f"demo_{i}" for i in range(dataset.num_episodes)]
    n_valid = int(round(valid_fraction * len(names)))
    perm = np.random.default_rng(seed).permutation(len(names))
    valid = sorted(names[i] for i in perm[:n_valid])
    train = [n for n in names if n not in valid]
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        total = 0
        for name, ep in zip(names, dataset.episodes, strict=True):
            g = data.create_group(name)
            g.attrs["num_samples"] = ep.num_steps
            total += ep.num_steps
            g.create_dataset("actions", data=ep.actions)
            g.create_dataset("states", data=ep.states[:-1])
            g.create_dataset("rewards", data=ep.rewards)
            g.create_dataset("dones", data=(ep.terminations | ep.truncations).astype(np.int64))
            g.create_dataset("obs/flat", data=ep.obs[:-1])
            g.create_dataset("next_obs/flat", data=ep.obs[1:])
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps({"env_name": dataset.task, "env_type": "dexteach",
                                             "env_kwargs": dataset.config})
        for key, members in (("train", train), ("valid", valid)):
            f.create_dataset(f"mask/{key}", data=np.array(members, dtype="S"))
    return path

