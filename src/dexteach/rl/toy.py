"""A batched torch toy task with two subtasks ("reach", "push") implementing the VecEnv protocol.

A point "hand" p moves in the plane with velocity actions (step 0.1 * a, a in [-1, 1]^2). An object o sits at
a random place; once the hand is within `grab_radius` of it the object moves with the hand (it is carried).
The goal g is another random place. Reward per step (eq 11 shape, two subtask terms): ``0.5 * exp(-3 |p - o|)
+ 0.5 * exp(-3 |o - g|)``, in [0, 1] = ``reward_range``. Subtask 0 ("reach") is done when the hand holds the
object; success when the object is within 0.1 of the goal. The episode terminates when the hand leaves the box
[-1.5, 1.5]^2 and is truncated after `max_episode_steps`. As in the simulator tasks, an env whose action has a
NaN / inf component gets a zero action, zero reward, is truncated, reset and counted in ``info["nan_resets"]``.

Observation (10): p, o, g, o - p, g - o. It is small enough that PPO with small nets solves it in seconds,
which makes it the learning test bed of `dexteach.rl` and the env of ``dexteach train --task toy``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from dexteach.errors import DexteachError
from dexteach.rl.demos import ArrayDemos


class ToyVecEnv:
    """Reach-then-push in 2-D; state is (N, ...) tensors on `device`, seeded by its own generator."""

    obs_dim = 10
    action_dim = 2
    subtasks = ("reach", "push")
    reward_range = (0.0, 1.0)

    def __init__(
        self,
        num_envs: int,
        seed: int = 0,
        device: str | torch.device = "cpu",
        max_episode_steps: int = 50,
        grab_radius: float = 0.15,
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise DexteachError(f"num_envs must be an int >= 1, got {num_envs!r}")
        self.num_envs, self.device = num_envs, torch.device(device)
        self.max_episode_steps, self.grab_radius = max_episode_steps, grab_radius
        self.gen = torch.Generator(device=self.device)
        self.gen.manual_seed(seed)
        z = torch.zeros(num_envs, 2, device=self.device)
        self.hand, self.obj, self.goal = z.clone(), z.clone(), z.clone()
        self.t = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.held = torch.zeros(num_envs, dtype=torch.bool, device=self.device)

    def _uniform(self, lo: float, hi: float) -> torch.Tensor:
        return lo + (hi - lo) * torch.rand(self.num_envs, 2, generator=self.gen, device=self.device)

    def _reset_where(self, mask: torch.Tensor) -> None:
        m = mask[:, None]
        self.hand = torch.where(m, self._uniform(-1.0, 1.0), self.hand)
        self.obj = torch.where(m, self._uniform(-0.8, 0.8), self.obj)
        self.goal = torch.where(m, self._uniform(-0.8, 0.8), self.goal)
        self.t = torch.where(mask, torch.zeros_like(self.t), self.t)
        self.held = self.held & ~mask

    def _obs(self) -> torch.Tensor:
        return torch.cat([self.hand, self.obj, self.goal, self.obj - self.hand, self.goal - self.obj], dim=-1)

    def reset(self) -> torch.Tensor:
        """Reset every env; returns obs (N, 10)."""
        self._reset_where(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        return self._obs()

    def step(self, actions: torch.Tensor):
        """Apply (N, 2) actions; returns obs, reward, terminated, truncated, info (auto-reset done envs)."""
        actions = torch.as_tensor(actions, device=self.device)
        want = (self.num_envs, self.action_dim)
        if not actions.is_floating_point() or tuple(actions.shape) != want:
            raise DexteachError(f"actions must be a float tensor of shape (num_envs, 2) = {want}, "
                                f"got {actions.dtype} {tuple(actions.shape)}")
        bad = ~torch.isfinite(actions).all(dim=-1)  # as the simulator tasks: zero action, reset, nan_resets
        delta = 0.1 * torch.where(bad[:, None], torch.zeros_like(actions), actions).clamp(-1.0, 1.0)
        self.hand = self.hand + delta
        self.held = self.held | ((self.hand - self.obj).norm(dim=-1) < self.grab_radius)
        self.obj = torch.where(self.held[:, None], self.obj + delta, self.obj)
        d_po, d_og = (self.hand - self.obj).norm(dim=-1), (self.obj - self.goal).norm(dim=-1)
        reach, push = 0.5 * torch.exp(-3.0 * d_po), 0.5 * torch.exp(-3.0 * d_og)
        reward = torch.where(bad, torch.zeros_like(reach), reach + push)
        self.t = self.t + 1
        terminated = (self.hand.abs() > 1.5).any(dim=-1)
        terminated = terminated & ~bad
        truncated = ((self.t >= self.max_episode_steps) & ~terminated) | bad
        success, subtask_done = d_og < 0.1, self.held.clone()
        final_obs = self._obs()
        done = terminated | truncated
        self._reset_where(done)
        info = {
            "final_obs": final_obs,
            "success": success,
            "subtask_done": subtask_done,
            "reward_terms": {"reach": reach, "push": push},
            "nan_resets": bad,
        }
        return self._obs(), reward, terminated, truncated, info

    def get_state(self) -> dict[str, Any]:
        """Everything needed to continue bit-exactly (tensors cloned, generator state)."""
        return {
            "hand": self.hand.clone(),
            "obj": self.obj.clone(),
            "goal": self.goal.clone(),
            "t": self.t.clone(),
            "held": self.held.clone(),
            "gen": self.gen.get_state(),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Inverse of `get_state`."""
        for k in ("hand", "obj", "goal", "t", "held"):
            setattr(self, k, state[k].to(self.device).clone())
        self.gen.set_state(state["gen"])

    def expert_action(self, noise: float = 0.0) -> torch.Tensor:
        """Scripted teacher: head for the object, then carry it to the goal; optional Gaussian noise."""
        target = torch.where(self.held[:, None], self.goal - self.obj + self.hand, self.obj)
        a = ((target - self.hand) / 0.1).clamp(-1.0, 1.0)
        if noise:
            a = a + noise * torch.randn(a.shape, generator=self.gen, device=self.device)
        return a.clamp(-1.0, 1.0)


def toy_demos(num_episodes: int = 6, noise: float = 0.3, seed: int = 123, max_episode_steps: int = 50) -> ArrayDemos:
    """Imperfect scripted demos of the toy task, one env per demo, labelled by subtask (0 until held)."""
    env = ToyVecEnv(num_episodes, seed=seed, max_episode_steps=max_episode_steps)
    obs = env.reset()
    rows: dict[str, list[np.ndarray]] = {"obs": [], "actions": [], "subtask": [], "episode": [], "reward": []}
    for _ in range(max_episode_steps):
        subtask = env.held.long()
        a = env.expert_action(noise)
        nxt, r, _, _, _ = env.step(a)
        rows["obs"].append(obs.numpy())
        rows["actions"].append(a.numpy())
        rows["subtask"].append(subtask.numpy())
        rows["episode"].append(np.arange(num_episodes))
        rows["reward"].append(r.numpy())
        obs = nxt
    cat = {k: np.concatenate(v) for k, v in rows.items()}
    return ArrayDemos(
        cat["obs"],
        cat["actions"],
        cat["subtask"],
        cat["episode"],
        cat["reward"],
        task="toy",
        subtasks=ToyVecEnv.subtasks,
    )
