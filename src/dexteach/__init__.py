"""dexteach: teach two simulated Shadow hands bimanual manipulation from imperfect demos plus RL (IBC-RL)."""

from __future__ import annotations

import os
from typing import Any

# MuJoCo reads MUJOCO_GL when it is first imported: default to headless EGL where there is no display
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

# OpenMP reads its wait policy when torch first loads: make waits passive now (see dexteach.threads)
from dexteach.threads import configure_waits  # noqa: E402

configure_waits()

__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    # keep `import dexteach` light: the simulator (mujoco, torch) loads on first use
    if name in ("TASKS", "make_vec"):
        from dexteach import tasks

        return getattr(tasks, name)
    raise AttributeError(f"module 'dexteach' has no attribute {name!r}")


from dexteach.envs.registration import register as _register_gym  # noqa: E402

_register_gym()


__all__ = ["TASKS", "make_vec", "__version__"]
