"""Memory estimate of a batch of envs, so that a too large ``num_envs`` is refused in one line before it is built.

Per env, the C backend keeps one `mujoco.MjData` (its dense buffer, ``nbuffer`` bytes, plus the part of its
contact arena a step uses, about as much again: measured 0.50-0.60 MB of RSS per env on the task scenes, 256 envs
after 30 zero-action steps, see docs/reliability.md) and the task layer keeps a few float64 source rows and
float32 observation rows per env. The estimate is checked against the memory the OS says is available.
"""

from __future__ import annotations

import os

import mujoco

from dexteach.errors import DexteachError

ROW_COPIES = 8  # source / observation rows alive at once in a step (source, obs, final obs, noise, clones)
MAX_SHARE = 0.8  # refuse when the estimate exceeds this share of the available memory


def per_env_bytes(model: mujoco.MjModel) -> int:
    """Estimated bytes per env: twice the MjData buffer (dense fields + arena in use) plus the torch rows."""
    data = mujoco.MjData(model)
    row = model.nq + 2 * model.nv + model.nsensordata  # the [qpos | qvel | qfrc | sensordata] source row
    return 2 * data.nbuffer + ROW_COPIES * row * (8 + 4)


def available_bytes() -> int | None:
    """MemAvailable from /proc/meminfo (Linux), else free physical pages from `os.sysconf`; None if unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_num_envs(model: mujoco.MjModel, num_envs: int, what: str) -> None:
    """Raise a one-line `DexteachError` when ``num_envs`` copies of `model` would not fit in available memory."""
    avail = available_bytes()
    if avail is None:
        return
    per_env = per_env_bytes(model)
    need = per_env * num_envs
    if need > MAX_SHARE * avail:
        fit = int(MAX_SHARE * avail // per_env)
        raise DexteachError(f"num_envs={num_envs} of {what} needs about {need / 2**30:.1f} GiB "
                            f"({per_env / 2**20:.2f} MiB per env) but only {avail / 2**30:.1f} GiB of memory is "
                            f"available; use at most about {fit} envs here")
