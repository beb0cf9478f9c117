"""Diagnostic: `dexteach train` with every env's first episode started at a random step (legged_gym's
``init_at_random_ep_len``), so that the 64 envs do not run their episodes in lockstep.

Usage: python desync_train.py SEED TRAIN_ARGS... (the arguments of `dexteach train`). A monkeypatch of the task's
full reset, for measuring only: not a dexteach option.
"""

import sys

import torch

from dexteach.cli import main
from dexteach.tasks.base import BimanualTask

_reset_all = BimanualTask._reset_all


def _desynced_reset(self):
    obs = _reset_all(self)
    gen = torch.Generator().manual_seed(int(sys.argv[1]))
    self.episode_step.copy_(torch.randint(0, self.max_episode_steps, (self.num_envs,), generator=gen))
    return obs


BimanualTask._reset_all = _desynced_reset
sys.exit(main(["train", *sys.argv[2:]]))
