"""The VecEnv protocol declares exactly what dexteach.rl uses of an env, and every env dexteach builds has it."""

import ast
from pathlib import Path
from typing import get_type_hints

import pytest
import torch

import dexteach
from dexteach.rl.toy import ToyVecEnv
from dexteach.vec_env import VecEnv

RL = Path(dexteach.__file__).parent / "rl"
HINTS = get_type_hints(VecEnv)
METHODS = {name for name, value in vars(VecEnv).items() if callable(value) and not name.startswith("_")}


def _env_attributes_used_by_rl() -> dict[str, list[str]]:
    """Attribute name -> where rl reads it of something named ``env`` (``env.x``, ``self.env.x``, ...)."""
    used: dict[str, list[str]] = {}
    for path in sorted(RL.glob("*.py")):
        if path.name == "toy.py":  # the toy env itself, and its expert reading its own internals
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if not isinstance(node, ast.Attribute):
                continue
            owner = node.value
            named = owner.id if isinstance(owner, ast.Name) else owner.attr if isinstance(owner, ast.Attribute) else ""
            if named == "env":
                used.setdefault(node.attr, []).append(f"{path.name}:{node.lineno}")
    return used


def test_protocol_declares_what_rl_uses():
    used = _env_attributes_used_by_rl()
    undeclared = {name: where for name, where in used.items() if name not in HINTS and name not in METHODS}
    assert not undeclared, f"rl reads env members the VecEnv protocol does not declare: {undeclared}"
    unused = (set(HINTS) | METHODS) - set(used)
    assert not unused, f"the VecEnv protocol declares members rl never reads: {sorted(unused)}"


def _check(env) -> None:
    assert isinstance(env, VecEnv)
    for name in (*HINTS, *METHODS):
        assert hasattr(env, name), name
    assert isinstance(env.num_envs, int) and env.num_envs == 2
    assert isinstance(env.obs_dim, int) and isinstance(env.action_dim, int) and isinstance(env.max_episode_steps, int)
    assert isinstance(env.device, torch.device)
    assert isinstance(env.subtasks, tuple) and all(isinstance(s, str) for s in env.subtasks)
    lo, hi = env.reward_range
    assert isinstance(lo, float) and isinstance(hi, float) and lo < hi
    obs = env.reset()
    assert obs.shape == (2, env.obs_dim) and obs.dtype == torch.float32
    obs, rew, term, trunc, info = env.step(torch.zeros(2, env.action_dim))
    assert obs.shape == (2, env.obs_dim) and rew.shape == (2,) and term.dtype == trunc.dtype == torch.bool
    assert {"final_obs", "success", "subtask_done", "reward_terms", "nan_resets"} <= set(info)
    assert info["final_obs"].shape == (2, env.obs_dim)
    env.set_state(env.get_state())


def test_toy_env_has_the_protocol():
    _check(ToyVecEnv(2))


@pytest.mark.parametrize("task", sorted(dexteach.TASKS))
def test_real_tasks_have_the_protocol(task):
    _check(dexteach.make_vec(task, 2, seed=0))
