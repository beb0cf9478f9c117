"""A short fixed rollout of every task, and its stored observations (``default_rollout.npz``).

Two sets, each regenerated only on purpose (``python tests/sim/default_rollout.py SET`` rewrites that set's arrays
and keeps the other's):

- ``dexteach``: ``physics="dexteach"`` with our scissors, i.e. the default before 2026-12-23. Its arrays (keys
  ``{variant}/{step}``) were written at commit 12f4b46, before the physics sets existed, and never since: the
  set reproduces those builds bit for bit.
- ``default``: today's default (``physics="reference"``, the reference scissors; keys ``default/{variant}/{step}``),
  written when the default changed: any change of the default shows.

`tests/sim/test_physics_sets.py` checks both. Env 0 gets zero actions, env 1 a fixed smooth pattern that moves
both bases and every finger (so base damping, contacts and friction all enter).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

FIXTURE = Path(__file__).with_name("default_rollout.npz")
VARIANTS = {"grasp_and_place": {}, "open_scissors": {}, "close_door": {}, "close_door-outward": {"variant": "outward"},
            "swing_cup": {}}
#: set -> (key prefix, its overrides per task)
SETS = {"dexteach": ("", {"physics": "dexteach", "open_scissors": {"scissors_geometry": "dexteach"}}),
        "default": ("default/", {})}
STEPS = 30
KEPT = (1, 10, 30)  # the steps whose observations are stored


def set_overrides(name: str, task: str) -> dict[str, object]:
    """The env overrides of set ``name`` for ``task``."""
    flat = {k: v for k, v in SETS[name][1].items() if not isinstance(v, dict)}
    return flat | SETS[name][1].get(task, {})


def rollout(key: str, set_name: str = "default", **overrides: object) -> dict[str, np.ndarray]:
    """Observations (2, obs_dim) after each step in `KEPT` of the fixed rollout of `VARIANTS[key]` in a set,
    under the fixture's names for that set."""
    import dexteach

    task = key.split("-")[0]
    env = dexteach.make_vec(task, 2, nthread=1, **VARIANTS[key], **(set_overrides(set_name, task) | overrides))
    env.reset()
    t = torch.arange(STEPS, dtype=torch.float64)[:, None]
    k = torch.arange(52, dtype=torch.float64)[None, :]
    pattern = (0.8 * torch.sin(0.25 * t + 0.7 * k)).float()  # (STEPS, 52)
    out = {}
    for i in range(STEPS):
        obs, *_ = env.step(torch.stack([torch.zeros(52), pattern[i]]))
        if i + 1 in KEPT:
            out[f"{SETS[set_name][0]}{key}/{i + 1}"] = obs.numpy().copy()
    return out


def main(argv: list[str]) -> int:
    import mujoco

    if len(argv) != 1 or argv[0] not in SETS:
        print(f"usage: python {Path(__file__).name} {{{','.join(SETS)}}}", file=sys.stderr)
        return 2
    arrays = dict(np.load(FIXTURE)) if FIXTURE.exists() else {}
    if str(arrays.get("mujoco_version", mujoco.__version__)) != mujoco.__version__:
        print(f"the fixture's other set was written with MuJoCo {arrays['mujoco_version']}", file=sys.stderr)
        return 2
    arrays["mujoco_version"] = np.array(mujoco.__version__)
    for key in VARIANTS:
        arrays |= rollout(key, argv[0])
    np.savez_compressed(FIXTURE, **arrays)
    print(f"wrote set {argv[0]} into {FIXTURE} ({len(arrays) - 1} arrays)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
