import pytest
import torch

from dexteach.rl import small, thesis

torch.set_num_threads(1)  # small nets gain nothing from 2 threads; 1 is robust on a shared machine


def tiny_config(method: str = "ppo", num_envs: int = 16):
    """A config small enough for sub-second iterations on 2 cores."""
    cfg = small()
    cfg.ppo = thesis().ppo  # the tests were calibrated with Table II's PPO (adaptive lr from 3e-4)
    cfg.method, cfg.num_envs, cfg.torch_threads = method, num_envs, 1
    cfg.policy.actor_hidden = (32, 32)
    cfg.policy.critic_hidden = (32, 32)
    cfg.episode_window = 16
    cfg.log.progress = False
    cfg.log.tensorboard = False
    cfg.log.poll_seconds = 0.01
    cfg.stuck.window = 5
    return cfg


@pytest.fixture
def cfg_factory():
    return tiny_config
