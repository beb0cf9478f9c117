"""`make_env`: a `dexteach.vec_env.VecEnv` by task name, for every layer that builds envs from a run's config.

``toy`` is `dexteach.rl.toy.ToyVecEnv` (no simulator needed), every other name goes through
``dexteach.make_vec``. It sits here, below the command line and the console, so that both can build a run's env
without one importing the other; nothing is imported until it is called. `run_env_kwargs` gives a run's
keyword arguments: the task config it started with, when its run dir stores one, so that resuming, evaluating
or rendering a run keeps the physics it was trained in after a default (or a physics set) changes.
"""

from __future__ import annotations

from typing import Any

from dexteach.errors import DexteachError


def make_env(task: str, num_envs: int, seed: int = 0, device: str = "cpu", **kwargs: Any) -> Any:
    """A VecEnv for `task`: the rl toy env for 'toy', else ``dexteach.make_vec``."""
    if task == "toy":
        from dexteach.rl.toy import ToyVecEnv

        return ToyVecEnv(num_envs, seed=seed, device=device, **kwargs)
    try:
        from dexteach import make_vec
    except ImportError as exc:
        raise DexteachError(f"task {task!r} needs dexteach.make_vec, which is not available ({exc})") from exc
    return make_vec(task, num_envs, seed=seed, device=device, **kwargs)


def run_env_kwargs(task: str, env_kwargs: dict[str, Any], task_config: dict[str, Any] | None) -> dict[str, Any]:
    """`make_env` keywords for a ``task`` run: its overrides, pinned to the full ``task_config`` it started with.

    ``env_kwargs`` are the run's overrides; ``task_config`` is the resolved config its run.json stores. Fields
    added since it was written take the value they had then (`dexteach.tasks.config.stored_config`). None (or
    empty) for the toy env and for runs from before it was stored, which all predate 2026-12-23's default
    change: those keep the earlier defaults their overrides do not set
    (`dexteach.tasks.config.predating_overrides`). ``preset`` and ``backend`` (not config fields) come from the
    overrides.
    """
    from dexteach.tasks import config_type
    from dexteach.tasks.config import predating_overrides, stored_config

    if not task_config:
        return predating_overrides(config_type(task), env_kwargs)
    keep = {k: v for k, v in env_kwargs.items() if k in ("preset", "backend")}
    return {**keep, **stored_config(dict(task_config), config_type(task))}
