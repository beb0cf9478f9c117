"""Gymnasium ids pass the env checker; the simulator CLI commands work and fail cleanly."""

import json

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dexteach  # noqa: F401 - registers the ids
from dexteach.cli import main
from dexteach.envs.registration import GYM_IDS


@pytest.mark.parametrize("env_id", list(GYM_IDS.values()))
def test_gymnasium_checker(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=64, height=48)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs, rew, term, trunc, info = env.step(env.action_space.sample())
    assert isinstance(rew, float) and "reward_terms" in info
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 5  # not a blank image
    env.close()


def test_tasks_command_lists_dims(capsys):
    assert main(["tasks", "--json"]) == 0
    rows = {r["task"]: r for r in json.loads(capsys.readouterr().out)}
    assert rows["grasp_and_place"]["obs_dim"] == 425 and rows["swing_cup"]["episode_length"] == 300
    assert rows["open_scissors"]["subtasks"] == ["reach", "manipulation"]


def test_render_writes_a_video(tmp_path):
    out = tmp_path / "v.mp4"
    assert main(["render", "--task", "swing_cup", "--out", str(out), "--steps", "6", "--width", "96",
                 "--height", "64", "--policy", "zero"]) == 0
    frames = imageio.mimread(out)
    assert len(frames) == 4 and frames[0].shape == (64, 96, 3)


def test_bench_sim_json(capsys):
    assert main(["bench", "sim", "--task", "open_scissors", "--num-envs", "2", "--steps", "3", "--rounds", "1",
                 "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["env_steps_per_s"] > 0 and r["raw_steps_per_s"] > 0 and 0 < r["ratio"]


def test_unknown_task_is_one_line_and_exit_2(capsys):
    assert main(["render", "--task", "juggle", "--steps", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "valid choices" in err[0]


def test_bad_config_override_exit_2(capsys):
    assert main(["render", "--task", "close_door", "--steps", "1", "--env", "variant=sideways"]) == 2
    assert "'inward', 'outward'" in capsys.readouterr().err
