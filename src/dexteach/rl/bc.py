"""Behaviour cloning (eq 17) on the same actor that PPO trains.

Loss: mean squared error between the actor's mean action pi_theta(s) and the demo action a, averaged over the
batch and the action dimensions (eq 17 writes a norm and calls it MSE; we use the MSE). Training runs for a
fixed number of epochs over minibatches; the small epoch count is the anti-overfitting mechanism of IBC-RL.
Only the actor MLP receives gradients; the critic is untouched.

Eq 17 moves only the mean, so the sampled policy (what every rollout uses) keeps PPO's std, 0.8 at the start,
which buries a good clone in noise. ``BCConfig.std='residual'`` then sets the std per action dimension to the
RMS residual of the clone on the demo pairs (the Gaussian maximum-likelihood std around the cloned mean),
times ``std_scale`` (1: the residual itself), clamped to [``std_min``, the current std]; ``'keep'`` is eq 17
as printed.
"""

from __future__ import annotations

from typing import Any

import torch

from dexteach.rl.actor_critic import ActorCritic
from dexteach.rl.config import BCConfig


def bc_loss(policy: ActorCritic, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """MSE(actor mean at `obs`, `actions`); obs (B, obs_dim), actions (B, action_dim)."""
    return (policy.mean(obs) - actions).pow(2).mean()


class BehaviourCloning:
    """Minibatched MSE regression of the actor mean onto demo actions; own Adam or PPO's optimiser."""

    def __init__(self, policy: ActorCritic, cfg: BCConfig, ppo_optimizer: torch.optim.Optimizer | None = None):
        self.policy, self.cfg = policy, cfg
        if cfg.optimizer == "ppo":
            if ppo_optimizer is None:
                raise ValueError("BCConfig.optimizer='ppo' needs the PPO optimiser")
            self.optimizer = ppo_optimizer
        else:
            self.optimizer = torch.optim.Adam(policy.actor.parameters(), lr=cfg.learning_rate)

    def fit(self, obs: torch.Tensor, actions: torch.Tensor, epochs: int) -> dict[str, float]:
        """Train for `epochs` passes over (obs, actions) in shuffled minibatches.

        Returns loss_before / loss_after (full-batch MSE), the number of gradient steps and, with
        std="residual", std_after (the mean of the std it set).
        """
        if obs.shape[0] == 0 or epochs <= 0:
            return {"loss_before": float("nan"), "loss_after": float("nan"), "steps": 0.0}
        with torch.no_grad():
            before = float(bc_loss(self.policy, obs, actions))
        steps = 0
        bs = max(1, self.cfg.minibatch_size)
        for _ in range(epochs):
            order = torch.randperm(obs.shape[0], device=obs.device)
            for idx in order.split(bs):
                loss = bc_loss(self.policy, obs[idx], actions[idx])
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                steps += 1
        with torch.no_grad():
            residual = self.policy.mean(obs) - actions
            after = float(residual.pow(2).mean())
            out = {"loss_before": before, "loss_after": after, "steps": float(steps)}
            if self.cfg.std == "residual":
                rms = residual.pow(2).mean(0).sqrt()
                std = torch.minimum((rms * self.cfg.std_scale).clamp_min(self.cfg.std_min), self.policy.std())
                self.policy.set_std(std)
                out["std_after"] = float(std.mean())
        return out

    def state_dict(self) -> dict[str, Any]:
        """Optimiser state (empty when sharing PPO's optimiser, which PPO saves)."""
        return {} if self.cfg.optimizer == "ppo" else {"optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Inverse of `state_dict`."""
        if "optimizer" in state and self.cfg.optimizer != "ppo":
            self.optimizer.load_state_dict(state["optimizer"])
