"""Bad input to the simulator tasks: non-finite actions, wrong action shapes and dtypes, too many envs."""

from __future__ import annotations

import subprocess
import sys

import mujoco
import pytest
import torch

from dexteach import TASKS, make_vec
from dexteach.errors import DexteachError
from dexteach.sim import constants as C
from dexteach.sim import memory

BASE_FORCE_X = 0  # right hand, first base component (a force)
LEFT_FINGER = C.HAND_ACTION_DIMS + C.BASE_DIMS + 3  # left hand, a finger joint target


@pytest.fixture(scope="module", params=sorted(TASKS))
def env(request):
    return make_vec(request.param, 2, seed=0)


def _assert_unstable_row(env, out, row):
    obs, reward, terminated, truncated, info = out
    assert torch.isfinite(obs).all() and torch.isfinite(info["final_obs"]).all()
    assert info["nan_resets"].tolist() == [row == 0, row == 1]
    assert reward[row] == 0.0 and bool(truncated[row]) and not bool(terminated[row])
    assert int(env.episode_step[row]) == 0  # reset
    assert int(env.episode_step[1 - row]) > 0  # the other env goes on


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_action_right_after_reset(env, value):
    env.reset()
    a = torch.zeros(2, 52)
    a[1, :] = 0.1
    a[0, BASE_FORCE_X] = value
    _assert_unstable_row(env, env.step(a), 0)
    ok = env.step(torch.zeros(2, 52))  # the next steps are normal again
    assert torch.isfinite(ok[0]).all() and not ok[4]["nan_resets"].any()


def test_non_finite_finger_action_mid_episode(env):
    env.reset()
    for _ in range(5):
        env.step(torch.zeros(2, 52))
    a = torch.zeros(2, 52)
    a[1, LEFT_FINGER] = float("nan")
    _assert_unstable_row(env, env.step(a), 1)
    for _ in range(3):
        obs, *_ = env.step(torch.zeros(2, 52))
        assert torch.isfinite(obs).all()


@pytest.mark.parametrize("bad", [torch.zeros(2, 51), torch.zeros(3, 52), torch.zeros(52), torch.zeros(1, 2, 52),
                                 torch.zeros(2, 52, dtype=torch.long), torch.zeros(2, 52, dtype=torch.bool),
                                 "abc", None])
def test_wrong_action_shape_or_dtype(env, bad):
    env.reset()
    with pytest.raises(DexteachError, match=r"shape \(num_envs, 52\) = \(2, 52\)"):
        env.step(bad)


def test_float64_numpy_actions_still_work(env):
    env.reset()
    obs, *_ = env.step(torch.zeros(2, 52, dtype=torch.float64).numpy())
    assert obs.shape == (2, env.obs_dim)


def test_memory_estimate_by_hand(monkeypatch):
    e = make_vec("open_scissors", 1)
    m = e.model
    row = m.nq + 2 * m.nv + m.nsensordata
    per_env = 2 * mujoco.MjData(m).nbuffer + 8 * row * (8 + 4)
    assert memory.per_env_bytes(m) == per_env
    assert 0.3 * 2**20 < per_env < 1.5 * 2**20  # measured RSS: 0.5-0.6 MB per env
    monkeypatch.setattr(memory, "available_bytes", lambda: int(per_env * 10 / 0.8) + 1)
    memory.check_num_envs(m, 10, "open_scissors")  # 10 envs fit in 80 % of it
    with pytest.raises(DexteachError, match=r"num_envs=11 of open_scissors needs about .* use at most about 10 envs"):
        memory.check_num_envs(m, 11, "open_scissors")


@pytest.mark.parametrize("task", sorted(TASKS))
def test_too_many_envs_refused_before_allocating(task):
    with pytest.raises(DexteachError, match=r"num_envs=10000000 .* GiB of memory is available"):
        make_vec(task, 10_000_000)
    with pytest.raises(DexteachError, match="num_envs must be >= 1"):
        make_vec(task, 0)


def test_cli_num_envs_100000_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "dexteach.cli", "train", "--task", "open_scissors", "--method", "ppo",
                        "--num-envs", "100000", "--out", str(tmp_path / "r"), "--no-progress"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "num_envs=100000 of open_scissors needs about" in r.stderr and not (tmp_path / "r").exists()


@pytest.mark.parametrize("value,expected", [(0.0, (0.0, 0.0)), (0.002, (0.0, 0.002)), ([0.001, 0.002], (0.001, 0.002))])
def test_noise_scalar_means_zero_to_x(value, expected):
    from dexteach.tasks.config import build_config

    for cls in TASKS.values():
        assert build_config(cls.config_type, {"obs_noise": value, "action_noise": value}).obs_noise == expected


@pytest.mark.parametrize("value", ["abc", [0.2, 0.1], [-0.1, 0.1], [0.1, 0.2, 0.3], float("nan")])
def test_bad_noise_is_one_line(value):
    from dexteach.tasks.config import TaskConfig, build_config

    with pytest.raises(DexteachError, match=r"obs_noise must be a range \[lo, hi\]"):
        build_config(TaskConfig, {"obs_noise": value})
