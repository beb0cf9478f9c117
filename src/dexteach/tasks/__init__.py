"""The task registry: one name -> one small task module. It drives `make_vec`, the CLI and the tests."""

from __future__ import annotations

from typing import Any

from dexteach.errors import DexteachError, check_choice
from dexteach.tasks.base import BimanualTask
from dexteach.tasks.close_door import CloseDoor
from dexteach.tasks.config import PRESETS, TaskConfig, build_config
from dexteach.tasks.grasp_and_place import GraspAndPlace
from dexteach.tasks.open_scissors import OpenScissors
from dexteach.tasks.swing_cup import SwingCup

TASKS: dict[str, type[BimanualTask]] = {
    cls.name: cls for cls in (GraspAndPlace, OpenScissors, CloseDoor, SwingCup)
}


def task_names() -> list[str]:
    """The registered task names, in registry order (what ``--task`` accepts besides ``toy``)."""
    return list(TASKS)


def config_type(task: str) -> type[TaskConfig] | None:
    """The config class of a registered task, None for other names (the toy env)."""
    return TASKS[task].config_type if task in TASKS else None


def make_vec(task: str, num_envs: int, seed: int = 0, device: str = "cpu", *, backend: str = "c",
             preset: str = "default", **config: Any) -> BimanualTask:
    """A batched env of ``task`` with ``num_envs`` copies (see `dexteach.vec_env.VecEnv`).

    ``preset`` (``default`` | ``thesis``): ``thesis`` sets Table I's state (the 428-dim ``thesis`` layout) and
    noise (Isaac Gym's Gaussian domain randomisation, docs/simulator.md); ``config`` overrides any field of the task's
    config dataclass (e.g. ``reward="bidexhands"``, ``obs_layout="thesis"``, ``variant="outward"``).
    """
    check_choice("task", task, TASKS)
    check_choice("preset", preset, PRESETS)
    if int(num_envs) < 1:
        raise DexteachError(f"num_envs must be >= 1, got {num_envs}")
    cls = TASKS[task]
    cfg = build_config(cls.config_type, {**PRESETS[preset], **config})
    return cls(int(num_envs), seed=seed, device=device, config=cfg, backend=backend)


__all__ = ["TASKS", "make_vec", "task_names", "config_type", "BimanualTask"]
