"""Proximal policy optimisation (eq 8), rsl_rl-style: act / process_env_step / compute_returns / update.

The loss maths lives in pure functions (`ppo_loss`, `gaussian_kl`) so tests can check them against
hand-computed numbers. `PPOConfig.mode` selects the clean behaviour or the reference (Bi-DexHands) quirks;
nothing else branches on it.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from dexteach.errors import DexteachError
from dexteach.rl.actor_critic import ActorCritic
from dexteach.rl.bc import bc_loss
from dexteach.rl.config import PPOConfig
from dexteach.rl.storage import RolloutStorage, compute_gae


def bounds_loss(mu: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of sum_dims max(|mu| - 1, 0)^2: how far the actor's means lie beyond [-1, 1]."""
    return (mu.abs() - 1.0).clamp_min(0.0).pow(2).sum(dim=-1).mean()


def ppo_loss(
    log_probs: torch.Tensor,
    old_log_probs: torch.Tensor,
    advantages: torch.Tensor,
    values: torch.Tensor,
    old_values: torch.Tensor,
    returns: torch.Tensor,
    entropy: torch.Tensor,
    clip: float,
    value_coef: float,
    entropy_coef: float,
    value_clip: float | None = None,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Clipped surrogate + value loss - entropy bonus, all (B,) inputs; returns (loss, parts).

    surrogate = mean(max(-A * r, -A * clip(r, 1-eps, 1+eps))) with r = exp(logp - old_logp);
    value = mean((returns - V)^2), or the max with the clipped prediction when `value_clip` is set.
    """
    ratio = torch.exp(log_probs - old_log_probs)
    surrogate = torch.max(-advantages * ratio, -advantages * ratio.clamp(1.0 - clip, 1.0 + clip)).mean()
    if value_clip is None:
        value_loss = (returns - values).pow(2).mean()
    else:
        clipped = old_values + (values - old_values).clamp(-value_clip, value_clip)
        value_loss = torch.max((returns - values).pow(2), (returns - clipped).pow(2)).mean()
    ent = entropy.mean()
    loss = surrogate + value_coef * value_loss - entropy_coef * ent
    return loss, {"surrogate": surrogate, "value": value_loss, "entropy": ent}


def gaussian_kl(mu_old: torch.Tensor, std_old: torch.Tensor, mu: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of KL(old || new) between diagonal Gaussians, summed over action dimensions."""
    kl = torch.log(std / std_old) + (std_old.pow(2) + (mu_old - mu).pow(2)) / (2.0 * std.pow(2)) - 0.5
    return kl.sum(-1).mean()


class RunningMeanStd:
    """Running mean and variance of a scalar stream, merged batch by batch (Chan et al.), in float64."""

    def __init__(self, device: torch.device):
        self.mean = torch.zeros((), dtype=torch.float64, device=device)
        self.var = torch.ones((), dtype=torch.float64, device=device)
        self.count = torch.zeros((), dtype=torch.float64, device=device)

    def update(self, x: torch.Tensor) -> None:
        """Merge the values of `x` (any shape) into the running moments; the first batch sets them."""
        x = x.detach().to(torch.float64).flatten()
        n = float(x.numel())
        mean, var = x.mean(), x.var(unbiased=False)
        total = self.count + n
        delta = mean - self.mean
        m2 = self.var * self.count + var * n + delta.pow(2) * self.count * n / total
        self.mean, self.var, self.count = self.mean + delta * n / total, m2 / total, total

    def std(self) -> torch.Tensor:
        return (self.var + 1e-8).sqrt()

    def normalise(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / self.std()).to(x.dtype)

    def denormalise(self, x: torch.Tensor) -> torch.Tensor:
        return (x * self.std() + self.mean).to(x.dtype)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"mean": self.mean.clone(), "var": self.var.clone(), "count": self.count.clone()}

    def load_state_dict(self, state: Any) -> None:
        """Inverse of `state_dict`; anything but three finite scalars is refused with one line."""
        keys = ("mean", "var", "count")
        if not (isinstance(state, dict) and all(
                isinstance(state.get(k), torch.Tensor) and state[k].numel() == 1 and bool(torch.isfinite(state[k]))
                for k in keys)):
            raise DexteachError("the checkpoint holds no finite value-normaliser moments, which "
                                "ppo.value_norm=true needs (saved by a run without it?)")
        for k in keys:
            setattr(self, k, state[k].to(device=self.mean.device, dtype=torch.float64).reshape(()).clone())


class PPO:
    """PPO on an `ActorCritic`, owning the rollout storage (on `device`) and one Adam over all parameters."""

    def __init__(self, policy: ActorCritic, cfg: PPOConfig, num_envs: int, device: torch.device | str = "cpu"):
        self.policy, self.cfg, self.device = policy, cfg, torch.device(device)
        self.learning_rate = cfg.learning_rate
        self.optimizer = torch.optim.Adam(policy.parameters(), lr=cfg.learning_rate)
        self.storage = RolloutStorage(cfg.num_steps, num_envs, policy.obs_dim, policy.action_dim, self.device)
        self.value_norm = RunningMeanStd(self.device) if cfg.value_norm else None

    def _value(self, obs: torch.Tensor) -> torch.Tensor:
        """V(obs) in the reward's units (the critic's output de-normalised under `value_norm`)."""
        v = self.policy.value(obs)
        return v if self.value_norm is None else self.value_norm.denormalise(v)

    # --- rollout ---------------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> torch.Tensor:
        """Sample actions for `obs` (N, obs_dim) and record obs, action, log-prob, value, mean, std.

        Runs without autograd (the stored rollout must not move with the policy), inside or outside
        ``torch.inference_mode``.
        """
        action, log_prob, value, mean = self.policy.act(obs)
        if self.value_norm is not None:
            value = self.value_norm.denormalise(value)
        self.storage.add(
            obs=obs,
            actions=action,
            log_probs=log_prob,
            values=value,
            mu=mean,
            kl_std=self.policy.kl_std().expand_as(mean),
        )
        return action

    def process_env_step(
        self,
        rewards: torch.Tensor,
        terminated: torch.Tensor,
        truncated: torch.Tensor,
        final_obs: torch.Tensor,
    ) -> None:
        """Record the env's answer to the last `act`; advances the storage by one step."""
        s = self.storage
        s.add(rewards=rewards, dones=(terminated | truncated).float(), truncated=truncated & ~terminated)
        if self.cfg.bootstrap_timeouts:
            s.add(final_obs=final_obs)
        s.advance()

    @torch.no_grad()
    def compute_returns(self, last_obs: torch.Tensor) -> None:
        """Fold timeout bootstraps into the rewards (default mode) and run GAE; one host sync per call."""
        s = self.storage
        if self.cfg.bootstrap_timeouts:
            mask = s.truncated
            idx = mask.nonzero(as_tuple=True)
            if idx[0].numel():
                s.rewards[idx] += self.cfg.gamma * self._value(s.final_obs[idx])
        last_values = self._value(last_obs)
        adv, ret = compute_gae(s.rewards, s.values, s.dones, last_values, self.cfg.gamma, self.cfg.lam)
        s.advantages.copy_(adv)
        s.returns.copy_(ret)

    # --- update ------------------------------------------------------------------------------------------
    def update(self, critic_only: bool = False, demo: tuple[torch.Tensor, torch.Tensor, float, int] | None = None,
               ) -> dict[str, float]:
        """`num_epochs` passes of `num_minibatches` Adam steps over the stored rollout; clears the storage.

        `critic_only`: the loss is the value term alone, the actor and its std get no gradient (so Adam leaves
        them exactly as they are, whatever its moments) and the adaptive learning rate holds.
        `demo` = (obs, actions, weight, batch): every minibatch's loss also gets weight x eq 17's MSE on `batch`
        demo pairs drawn at random (`BCConfig.aux_weight`); not with `critic_only`.
        """
        cfg, s = self.cfg, self.storage
        obs, actions = s.flat("obs"), s.flat("actions")
        old_logp, old_values, returns = s.flat("log_probs"), s.flat("values"), s.flat("returns")
        old_mu, old_kl_std = s.flat("mu"), s.flat("kl_std")
        advantages = s.flat("advantages")
        if self.value_norm is not None:  # the critic learns the returns in the running moments' units
            self.value_norm.update(returns)
            returns, old_values = self.value_norm.normalise(returns), self.value_norm.normalise(old_values)
        if cfg.normalize_advantages:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        sums: dict[str, float] = {"surrogate": 0.0, "value": 0.0, "entropy": 0.0, "kl": 0.0}
        n, early_stop = 0, cfg.target_kl is not None and not critic_only
        for _ in range(cfg.num_epochs):
            for idx in s.minibatch_indices(cfg.num_minibatches, cfg.shuffle):
                logp, ent, values, mu = self.policy.evaluate(obs[idx], actions[idx])
                kl_std = self.policy.kl_std().expand_as(mu)
                with torch.no_grad():
                    kl = gaussian_kl(old_mu[idx], old_kl_std[idx], mu, kl_std).item()
                if early_stop and kl > cfg.target_kl:
                    break
                if cfg.schedule == "adaptive" and not critic_only:
                    self._adapt_lr(kl)
                loss, parts = ppo_loss(
                    logp,
                    old_logp[idx],
                    advantages[idx],
                    values,
                    old_values[idx],
                    returns[idx],
                    ent,
                    cfg.clip,
                    cfg.value_coef,
                    cfg.entropy_coef,
                    cfg.value_clip,
                )
                if cfg.bounds_coef > 0 and not critic_only:
                    parts["bounds"] = bounds_loss(mu)
                    loss = loss + cfg.bounds_coef * parts["bounds"]
                if critic_only:
                    loss = cfg.value_coef * parts["value"]
                elif demo is not None:
                    d_obs, d_act, weight, batch = demo
                    pick = torch.randint(d_obs.shape[0], (min(batch, d_obs.shape[0]),), device=d_obs.device)
                    parts["bc_aux"] = bc_loss(self.policy, d_obs[pick], d_act[pick])
                    loss = loss + weight * parts["bc_aux"]
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                parts.update(self._clip_gradients())
                self.optimizer.step()
                for k, v in parts.items():
                    sums[k] = sums.get(k, 0.0) + float(v.detach())
                sums["kl"] += kl
                n += 1
            else:
                continue
            break  # the KL early stop ends every epoch
        s.clear()
        out = {k: v / max(n, 1) for k, v in sums.items()}
        if early_stop:
            out["steps"] = float(n)
        out["learning_rate"] = self.learning_rate
        out["std"] = float(self.policy.std().detach().mean())
        return out

    def _clip_gradients(self) -> dict[str, torch.Tensor]:
        """Clip the gradients as `PPOConfig.grad_clip` says; returns the norms before the clip."""
        cfg, policy = self.cfg, self.policy
        if cfg.grad_clip == "global":
            return {"grad_norm": nn.utils.clip_grad_norm_(policy.parameters(), cfg.max_grad_norm)}
        return {
            "grad_norm_actor": nn.utils.clip_grad_norm_(policy.policy_parameters(), cfg.max_grad_norm),
            "grad_norm_critic": nn.utils.clip_grad_norm_(policy.value_parameters(), cfg.max_grad_norm),
        }

    def anneal(self, progress: float) -> None:
        """Under schedule='linear', set the learning rate for a run `progress` (0..1) of the way to its budget."""
        if self.cfg.schedule != "linear":
            return
        self._set_lr(max(self.cfg.lr_min, self.cfg.learning_rate * (1.0 - progress)))

    def _adapt_lr(self, kl: float) -> None:
        cfg = self.cfg
        if kl > 2.0 * cfg.desired_kl:
            self._set_lr(max(cfg.lr_min, self.learning_rate / cfg.lr_factor))
        elif 0.0 < kl < cfg.desired_kl / 2.0:
            self._set_lr(min(cfg.lr_max, self.learning_rate * cfg.lr_factor))

    def _set_lr(self, lr: float) -> None:
        self.learning_rate = lr
        for group in self.optimizer.param_groups:
            group["lr"] = lr

    # --- persistence -----------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Networks, optimiser and current learning rate."""
        return {
            "policy": self.policy.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "learning_rate": self.learning_rate,
            **({} if self.value_norm is None else {"value_norm": self.value_norm.state_dict()}),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Inverse of `state_dict`."""
        self.policy.load_state_dict(state["policy"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.learning_rate = float(state["learning_rate"])
        if self.value_norm is not None:
            self.value_norm.load_state_dict(state.get("value_norm"))
