import torch
from torch import nn

from dexteach.rl import PPO, ActorCritic, PolicyConfig, PPOConfig, compute_gae


def col(*xs):
    return torch.tensor(xs, dtype=torch.float32)[:, None]


def test_gae_three_steps_by_hand():
    adv, ret = compute_gae(col(1, 2, 3), col(0.5, 1.0, 1.5), col(0, 0, 0), torch.tensor([2.0]), 0.9, 0.8)
    # delta2 = 3 + .9*2 - 1.5 = 3.3; delta1 = 2 + .9*1.5 - 1 = 2.35; delta0 = 1 + .9*1 - .5 = 1.4
    expected = [1.4 + 0.72 * (2.35 + 0.72 * 3.3), 2.35 + 0.72 * 3.3, 3.3]
    assert torch.allclose(adv[:, 0], torch.tensor(expected))
    assert torch.allclose(ret, adv + col(0.5, 1.0, 1.5))


def test_gae_terminal_cuts_bootstrap_and_trace():
    adv, _ = compute_gae(col(1, 2, 3), col(0.5, 1.0, 1.5), col(0, 1, 0), torch.tensor([2.0]), 0.9, 0.8)
    # step 1 ends the episode: delta1 = 2 - 1 = 1, no carry from step 2
    assert torch.allclose(adv[:, 0], torch.tensor([1.4 + 0.72 * 1.0, 1.0, 3.3]))


def _linear_value_ppo(mode: str) -> PPO:
    cfg = PPOConfig(mode=mode, gamma=0.9, lam=0.8, num_steps=3)
    policy = ActorCritic(1, 1, PolicyConfig(actor_hidden=(), critic_hidden=()))
    with torch.no_grad():  # V(s) = s
        policy.critic[0].weight.fill_(1.0)
        policy.critic[0].bias.zero_()
    return PPO(policy, cfg, num_envs=2)


def _fill(ppo: PPO) -> None:
    obs = [col(0.5, 0.5), col(1.0, 1.0), col(1.5, 1.5)]  # rows: env 0, env 1
    rew = [torch.tensor([1.0, 1.0]), torch.tensor([2.0, 2.0]), torch.tensor([3.0, 3.0])]
    term = [torch.tensor([False, False]), torch.tensor([False, True]), torch.tensor([False, False])]
    trunc = [torch.tensor([False, False]), torch.tensor([True, True]), torch.tensor([False, False])]
    final = [obs[0], col(4.0, 4.0), obs[2]]
    with torch.inference_mode():
        for t in range(3):
            ppo.act(obs[t].reshape(2, 1))
            ppo.process_env_step(rew[t], term[t], trunc[t], final[t].reshape(2, 1))
        ppo.compute_returns(col(2.0, 2.0).reshape(2, 1))


def test_timeout_bootstrap_adds_gamma_v_final_obs():
    ppo = _linear_value_ppo("default")
    _fill(ppo)
    r = ppo.storage.returns
    # env 0 truncated at t=1 with V(final_obs)=4: reward1 = 2 + .9*4 = 5.6, then cut
    a1 = 5.6 - 1.0
    assert torch.allclose(r[:, 0], torch.tensor([1.4 + 0.72 * a1 + 0.5, a1 + 1.0, 3.3 + 1.5]))
    # env 1 terminated (and truncated) at t=1: no bootstrap
    assert torch.allclose(r[:, 1], torch.tensor([1.4 + 0.72 * 1.0 + 0.5, 2.0, 4.8]))


def test_reference_mode_treats_timeouts_as_terminal():
    ppo = _linear_value_ppo("reference")
    _fill(ppo)
    r = ppo.storage.returns
    assert torch.allclose(r[:, 0], r[:, 1])
    assert torch.allclose(r[:, 0], torch.tensor([2.62, 2.0, 4.8]))


def test_orthogonal_init_gains():
    policy = ActorCritic(8, 2, PolicyConfig(actor_hidden=(16,), critic_hidden=(16,)))
    out = policy.actor[-1].weight
    # orthogonal rows scaled by 0.01: W W^T = 1e-4 I
    assert torch.allclose(out @ out.T, 1e-4 * torch.eye(2), atol=1e-6)
    assert isinstance(policy.actor[1], nn.ELU)
