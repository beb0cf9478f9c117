"""The `Backend` protocol says what the tasks use: both backends implement it, ``src/`` reads nothing else, and
the Warp pool sizes live on the tasks (``sim/`` names no task)."""

import inspect
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import dexteach
from dexteach.sim.backend import Backend, CBackend
from dexteach.sim.pools import DEFAULT_POOL, PoolSize

SRC = Path(dexteach.__file__).parent


def _members() -> tuple[set[str], set[str]]:
    """(data attributes, methods) the protocol declares."""
    attrs = set(Backend.__annotations__)
    methods = {k for k, v in vars(Backend).items() if inspect.isfunction(v) and not k.startswith("_")}
    return attrs, methods


def _same_signatures(cls: type) -> None:
    for name in _members()[1]:
        want = list(inspect.signature(getattr(Backend, name)).parameters)
        assert list(inspect.signature(getattr(cls, name)).parameters) == want, (cls.__name__, name)


def test_src_reads_only_protocol_members_from_a_backend():
    used = set()
    for path in SRC.rglob("*.py"):
        used |= set(re.findall(r"\w\.backend\.([a-z_]\w*)", path.read_text()))
    attrs, methods = _members()
    # what the task layer once probed with getattr/hasattr is declared now
    assert {"dtype", "overflow", "masked_resets", "write_rows_masked", "data", "nthread"} <= used
    assert used <= attrs | methods, used - attrs - methods
    assert "reset" not in methods  # called by nobody: deleted


def test_c_backend_implements_the_protocol():
    env = dexteach.make_vec("open_scissors", 3)
    b = env.backend
    assert isinstance(b, CBackend) and isinstance(b, Backend)
    attrs, methods = _members()
    assert all(hasattr(b, m) for m in attrs | methods)
    _same_signatures(CBackend)
    assert b.dtype == torch.float64 and b.masked_resets is False and b.nthread >= 1
    assert b.overflow() is None
    env.reset()
    assert "overflow" not in env.step(torch.zeros(3, env.action_dim))[4]  # the C engine never overflows


def test_c_backend_masked_write_touches_only_masked_envs():
    env = dexteach.make_vec("open_scissors", 3)
    b = env.backend
    env.reset()
    home = {k: v[0].copy() for k, v in b.get_state().items()}
    env.step(torch.rand(3, env.action_dim, generator=torch.Generator().manual_seed(0)) * 2 - 1)
    before = b.get_state()
    b.write_rows_masked(torch.tensor([False, True, False]), home)
    after = b.get_state()
    for f, row in home.items():
        assert np.array_equal(after[f][1], row), f
        assert np.array_equal(after[f][[0, 2]], before[f][[0, 2]]), f
    assert not np.array_equal(before["qpos"][1], home["qpos"])  # the write changed something


def test_warp_backend_class_implements_the_protocol():
    pytest.importorskip("mujoco_warp")
    from dexteach.sim.warp_backend import WarpBackend  # no model built here: tests/warp checks an instance

    _same_signatures(WarpBackend)
    assert WarpBackend.dtype == torch.float32 and WarpBackend.masked_resets is True
    assert not hasattr(WarpBackend, "reset")


def test_every_task_declares_its_warp_pools():
    for name, cls in dexteach.TASKS.items():
        assert isinstance(vars(cls).get("warp_pool"), PoolSize), name  # on the task class itself
        assert cls.warp_pool != DEFAULT_POOL, name


def test_sim_names_no_task():
    for path in (SRC / "sim").rglob("*.py"):
        text = path.read_text()
        assert not [t for t in dexteach.TASKS if t in text], path


def test_pool_sizes_and_overrides(monkeypatch):
    for var in ("DEXTEACH_WARP_NCONMAX", "DEXTEACH_WARP_NJMAX", "DEXTEACH_WARP_NACONMAX"):
        monkeypatch.delenv(var, raising=False)
    p = PoolSize(nconmax=24, njmax=272, ncon_world=56)
    assert p.resolve(4096) == (24, 272, 24 * 4096)
    assert p.resolve(1) == (24, 272, 56)  # few worlds: the pool never drops below one busy world
    assert p.resolve(10, nconmax=5, njmax=50) == (5, 50, 50)
    assert p.resolve(10, naconmax=100) == (24, 272, 100)
    monkeypatch.setenv("DEXTEACH_WARP_NJMAX", "77")
    monkeypatch.setenv("DEXTEACH_WARP_NCONMAX", "3")
    assert p.resolve(10) == (3, 77, 30)  # an override drops the one-world floor
    assert p.resolve(10, njmax=90)[1] == 90  # an explicit argument beats the environment


def test_tasks_import_without_warp():
    code = ("import sys; sys.modules['warp'] = sys.modules['mujoco_warp'] = None; import dexteach.tasks as t; "
            "print(t.TASKS['close_door'].warp_pool.njmax)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "160"
