"""Preallocated rollout storage on the env's device and the GAE estimator (eq 5-7).

How timeouts enter GAE: a step that ends an episode (terminated or truncated) is a done and cuts the bootstrap
(``dones[t] = 1`` masks V(s_{t+1}) and the running advantage). For a *truncated* (time-limit) step that is not
also terminated, the default PPO mode first adds ``gamma * V(final_obs)`` to that step's reward, so the
cut-off return still contains the value of the state the episode would have continued from (the usual
SB3-style approach). The reference mode skips that and treats timeouts as terminal.
"""

from __future__ import annotations

import torch


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    dones: torch.Tensor,
    last_values: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation over a rollout.

    Args:
        rewards: (T, N) reward after action t (timeout bootstraps already folded in, see module docstring).
        values: (T, N) V(s_t) from the rollout.
        dones: (T, N) 1 where the episode ended at step t (terminated or truncated), else 0.
        last_values: (N,) V(s_T) of the observation after the last step.
        gamma: discount. lam: GAE lambda.

    Returns:
        (advantages, returns), both (T, N); returns = advantages + values (the GAE value target, eq 6).
    """
    steps = rewards.shape[0]
    advantages = torch.zeros_like(rewards)
    not_done = 1.0 - dones.to(rewards.dtype)
    running = torch.zeros_like(last_values)
    next_values = last_values
    for t in reversed(range(steps)):
        delta = rewards[t] + gamma * next_values * not_done[t] - values[t]
        running = delta + gamma * lam * not_done[t] * running
        advantages[t] = running
        next_values = values[t]
    return advantages, advantages + values


class RolloutStorage:
    """(T, N, ...) buffers for one rollout; filled step by step by `PPO`, then read as a flat batch."""

    def __init__(self, num_steps: int, num_envs: int, obs_dim: int, action_dim: int, device: torch.device):
        def z(*shape: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
            return torch.zeros(num_steps, num_envs, *shape, dtype=dtype, device=device)

        self.num_steps, self.num_envs, self.device = num_steps, num_envs, device
        self.obs = z(obs_dim)
        self.actions = z(action_dim)
        self.log_probs = z()
        self.values = z()
        self.mu = z(action_dim)
        self.kl_std = z(action_dim)
        self.rewards = z()
        self.dones = z()
        self.truncated = z(dtype=torch.bool)
        self.final_obs = z(obs_dim)
        self.advantages = z()
        self.returns = z()
        self.step = 0

    def add(self, **tensors: torch.Tensor) -> None:
        """Copy named per-env tensors into slot `step` (does not advance it)."""
        for name, value in tensors.items():
            getattr(self, name)[self.step].copy_(value)

    def advance(self) -> None:
        """Move to the next time slot; raises when the rollout is already full."""
        if self.step >= self.num_steps:
            raise RuntimeError("rollout storage overflow: call clear() after each update")
        self.step += 1

    def clear(self) -> None:
        """Start a new rollout."""
        self.step = 0

    def flat(self, name: str) -> torch.Tensor:
        """Buffer `name` as (T*N, ...), time-major (index = t * N + env)."""
        buf = getattr(self, name)
        return buf.reshape(self.num_steps * self.num_envs, *buf.shape[2:])

    def minibatch_indices(self, num_minibatches: int, shuffle: bool) -> list[torch.Tensor]:
        """Index sets covering the batch once: a random permutation split in chunks, or contiguous chunks."""
        total = self.num_steps * self.num_envs
        order = torch.randperm(total, device=self.device) if shuffle else torch.arange(total, device=self.device)
        return list(order.chunk(num_minibatches))
