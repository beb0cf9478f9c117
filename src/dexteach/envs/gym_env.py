"""Single-env Gymnasium view of a task: ``gymnasium.make("dexteach/OpenScissors-v0", render_mode="rgb_array")``.

It wraps a one-env `BimanualTask`. ``step`` returns the observation the episode ended in (the batched env has
already reset itself; Gymnasium's caller then calls ``reset``). Observations are float32 in [-5, 5], actions
float32 in [-1, 1]^52.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch

from dexteach.envs.registration import GYM_IDS  # noqa: F401 - re-exported


class DexteachGymEnv(gym.Env):
    """One env of a dexteach task behind the Gymnasium API."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, task: str, render_mode: str | None = None, width: int = 640, height: int = 480,
                 **config: Any) -> None:
        from dexteach.tasks import make_vec

        self.task = make_vec(task, 1, **config)
        clip = self.task.cfg.clip_obs
        self.observation_space = gym.spaces.Box(-clip, clip, (self.task.obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (self.task.action_dim,), np.float32)
        self.render_mode = render_mode
        self._size = (width, height)
        self._renderer = None
        self.spec_max_steps = self.task.max_episode_steps

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Reset the episode; ``seed`` re-seeds the noise generator."""
        super().reset(seed=seed)
        if seed is not None:
            self.task.seed(seed)
        obs = self.task.reset()
        return obs[0].numpy().astype(np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One control step (1/60 s)."""
        a = torch.as_tensor(np.asarray(action, dtype=np.float32)).reshape(1, -1)
        obs, rew, term, trunc, info = self.task.step(a)
        done = bool(term[0] or trunc[0])
        out = (info["final_obs"] if done else obs)[0].numpy().astype(np.float32)
        extra = {
            "success": bool(info["success"][0]),
            "subtask_done": bool(info["subtask_done"][0]),
            "reward_terms": {k: float(v[0]) for k, v in info["reward_terms"].items()},
        }
        return out, float(rew[0]), bool(term[0]), bool(trunc[0]), extra

    def render(self) -> np.ndarray | None:
        """An RGB frame (H, W, 3) of the scene when ``render_mode="rgb_array"``."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from dexteach.render import FrameRenderer

            self._renderer = FrameRenderer(self.task, width=self._size[0], height=self._size[1])
        return self._renderer.frame()

    def close(self) -> None:
        """Release the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
