"""Shared fixtures of the MuJoCo Warp backend tests (Warp's CPU device, a few worlds, one compiled model).

Compiling a model's kernels costs ~50-60 s on a cold cache and ~2 s warm, so every test uses the same scene
(Open the Scissor with the forearm meshes out of collisions, the closest-matching variant of the notes) through
session fixtures, and the kernel cache lives in a stable dir (``WARP_CACHE_PATH``, default
``~/.cache/dexteach-warp``) that survives between sessions.
"""

import os
from pathlib import Path

import pytest

# before warp is imported anywhere: the kernel cache dir is read once, at warp's initialisation
os.environ.setdefault("WARP_CACHE_PATH", str(Path("~/.cache/dexteach-warp").expanduser()))

TASK = "open_scissors"
CONFIG = {"forearm_collision": False}
NUM_ENVS = 8


@pytest.fixture(scope="session")
def scene():
    """The one scene every test uses: task name, config overrides and world count."""
    return {"task": TASK, "config": dict(CONFIG), "num_envs": NUM_ENVS}


@pytest.fixture(scope="session")
def warp_cache():
    """The kernel cache dir; skips the tests when the ``[warp]`` extra is not installed."""
    pytest.importorskip("mujoco_warp")
    pytest.importorskip("warp")
    path = Path(os.environ["WARP_CACHE_PATH"])
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture(scope="session")
def c_env(warp_cache):
    """The C-engine env of the test task, reset."""
    import torch

    from dexteach.tasks import make_vec

    torch.set_num_threads(1)
    env = make_vec(TASK, NUM_ENVS, seed=0, **CONFIG)
    env.reset()
    return env


@pytest.fixture(scope="session")
def warp_env(warp_cache):
    """The same task on the warp backend (Warp's CPU device), reset; compiles the model's kernels once."""
    from dexteach.tasks import make_vec

    env = make_vec(TASK, NUM_ENVS, seed=0, backend="warp", device="cpu", **CONFIG)
    env.reset()
    return env


@pytest.fixture(scope="session")
def c_states(c_env):
    """C-engine physics states (get_state dicts) along a random-action rollout: contact-rich hand states."""
    import torch

    gen = torch.Generator().manual_seed(123)
    start = c_env.get_state()
    states = []
    for i in range(24):
        c_env.step(torch.rand(NUM_ENVS, c_env.action_dim, generator=gen) * 2 - 1)
        if i % 2 == 1:
            states.append(c_env.backend.get_state())
    c_env.set_state(start)
    return states
