"""Gaussian actor-critic with separate actor and critic MLPs and a state-independent log-std.

Layered like rsl_rl's ``ActorCritic``: the module only maps observations to a distribution and a value; the
algorithm (`dexteach.rl.ppo.PPO`) and behaviour cloning (`dexteach.rl.bc.BehaviourCloning`) both train it.
``squared_std=True`` reproduces the reference (Bi-DexHands) quirk of passing exp(log_std)^2 as the scale.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.distributions import Normal

from dexteach.rl.config import PolicyConfig

_ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh}


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, activation: str) -> nn.Sequential:
    """Linear layers of sizes in_dim -> *hidden -> out_dim with `activation` between them."""
    layers: list[nn.Module] = []
    dims = (in_dim, *hidden)
    for a, b in zip(dims[:-1], dims[1:], strict=False):
        layers += [nn.Linear(a, b), _ACTIVATIONS[activation]()]
    layers.append(nn.Linear(dims[-1], out_dim))
    return nn.Sequential(*layers)


def _orthogonal_(net: nn.Sequential, out_gain: float) -> None:
    linears = [m for m in net if isinstance(m, nn.Linear)]
    for i, lin in enumerate(linears):
        nn.init.orthogonal_(lin.weight, gain=out_gain if i == len(linears) - 1 else math.sqrt(2))
        nn.init.zeros_(lin.bias)


class ActorCritic(nn.Module):
    """Actor mean MLP, critic value MLP and a learned ``log_std`` vector (one per action dimension).

    Shapes: obs (B, obs_dim) -> mean (B, action_dim), value (B,).
    """

    def __init__(self, obs_dim: int, action_dim: int, cfg: PolicyConfig, squared_std: bool = False):
        super().__init__()
        self.obs_dim, self.action_dim, self.squared_std = obs_dim, action_dim, squared_std
        self.actor = mlp(obs_dim, tuple(cfg.actor_hidden), action_dim, cfg.activation)
        self.critic = mlp(obs_dim, tuple(cfg.critic_hidden), 1, cfg.activation)
        self.log_std = nn.Parameter(torch.full((action_dim,), math.log(cfg.init_std)))
        if cfg.orthogonal_init:
            _orthogonal_(self.actor, 0.01)
            _orthogonal_(self.critic, 1.0)

    def policy_parameters(self) -> list[nn.Parameter]:
        """The parameters that shape the action distribution: the actor MLP and ``log_std``."""
        return [*self.actor.parameters(), self.log_std]

    def value_parameters(self) -> list[nn.Parameter]:
        """The critic's parameters."""
        return list(self.critic.parameters())

    def mean(self, obs: torch.Tensor) -> torch.Tensor:
        """Deterministic action (the distribution mean): used by BC and evaluation."""
        return self.actor(obs)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """State value V(s), shape (B,)."""
        return self.critic(obs).squeeze(-1)

    def std(self) -> torch.Tensor:
        """Effective action std: exp(log_std), or exp(log_std)^2 in the reference quirk."""
        s = self.log_std.exp()
        return s * s if self.squared_std else s

    @torch.no_grad()
    def set_std(self, std: torch.Tensor) -> None:
        """Make the effective action std `std` (action_dim,), in either std convention."""
        log = std.to(self.log_std).log()
        self.log_std.copy_(0.5 * log if self.squared_std else log)

    def kl_std(self) -> torch.Tensor:
        """The std the adaptive-LR KL estimate assumes: always exp(log_std) (a reference-mode quirk)."""
        return self.log_std.exp()

    def distribution(self, obs: torch.Tensor) -> tuple[Normal, torch.Tensor]:
        """The diagonal Gaussian policy at `obs` and its mean."""
        mean = self.actor(obs)  # unvalidated: a diverged update's NaN reaches `Trainer`'s finite check, no ValueError
        return Normal(mean, self.std().expand_as(mean), validate_args=False), mean

    def act(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Sample: returns (action, log_prob (B,), value (B,), mean)."""
        dist, mean = self.distribution(obs)
        action = dist.sample()
        return action, dist.log_prob(action).sum(-1), self.value(obs), mean

    def evaluate(
        self, obs: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """For the update: (log_prob (B,), entropy (B,), value (B,), mean) of given actions."""
        dist, mean = self.distribution(obs)
        return dist.log_prob(actions).sum(-1), dist.entropy().sum(-1), self.value(obs), mean
