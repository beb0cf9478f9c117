import math

import pytest
import torch

from dexteach.rl import PPO, ActorCritic, PolicyConfig, PPOConfig, RolloutStorage, gaussian_kl, ppo_loss


def test_ppo_loss_ratio_clipping_by_hand():
    old = torch.zeros(4)
    logp = torch.log(torch.tensor([1.5, 0.5, 1.5, 0.5]))
    adv = torch.tensor([1.0, 1.0, -1.0, -1.0])
    values, returns = torch.zeros(4), torch.tensor([1.0, 0.0, 0.0, 2.0])
    loss, parts = ppo_loss(logp, old, adv, values, values, returns, torch.zeros(4), 0.2, 2.0, 0.0)
    # per sample -min(rA, clip(r)A): -1.2, -0.5, +1.5, +0.8
    assert parts["surrogate"].item() == pytest.approx(0.6 / 4)
    assert parts["value"].item() == pytest.approx(1.25)
    assert loss.item() == pytest.approx(0.15 + 2 * 1.25)


def test_value_clipping_takes_the_pessimistic_loss():
    one = torch.ones(1)
    _, parts = ppo_loss(one * 0, one * 0, one, one, one * 0, one * 2, one * 0, 0.2, 1.0, 0.0, value_clip=0.2)
    assert parts["value"].item() == pytest.approx(1.8**2)


def test_gaussian_kl_by_hand():
    kl = gaussian_kl(torch.zeros(1, 1), torch.ones(1, 1), torch.ones(1, 1), 2 * torch.ones(1, 1))
    assert kl.item() == pytest.approx(math.log(2) + (1 + 1) / 8 - 0.5)


@pytest.mark.parametrize("squared, expected", [(False, 0.8), (True, 0.64)])
def test_reference_std_quirk(squared, expected):
    torch.manual_seed(0)
    policy = ActorCritic(3, 4, PolicyConfig(actor_hidden=(8,), critic_hidden=(8,), init_std=0.8), squared)
    obs = torch.zeros(20000, 3)
    with torch.no_grad():
        actions, *_, mean = policy.act(obs)
    assert (actions - mean).std().item() == pytest.approx(expected, abs=0.01)
    assert torch.allclose(policy.kl_std(), torch.full((4,), 0.8))  # the KL estimate assumes exp(log_std)


def test_sequential_minibatches_are_fixed_contiguous_chunks():
    s = RolloutStorage(8, 4, 1, 1, torch.device("cpu"))
    a, b = s.minibatch_indices(4, shuffle=False), s.minibatch_indices(4, shuffle=False)
    assert [c.tolist() for c in a] == [list(range(i * 8, i * 8 + 8)) for i in range(4)]
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=False))


def test_shuffled_minibatches_cover_everything_once_and_change():
    torch.manual_seed(0)
    s = RolloutStorage(8, 4, 1, 1, torch.device("cpu"))
    a, b = s.minibatch_indices(4, shuffle=True), s.minibatch_indices(4, shuffle=True)
    assert sorted(torch.cat(a).tolist()) == list(range(32))
    assert [len(c) for c in a] == [8, 8, 8, 8]
    assert not torch.equal(torch.cat(a), torch.cat(b))
    assert not torch.equal(torch.cat(a), torch.arange(32))


def _filled_ppo(cfg: PPOConfig, n: int = 16) -> PPO:
    torch.manual_seed(1)
    policy = ActorCritic(3, 2, PolicyConfig(actor_hidden=(16,), critic_hidden=(16,)), cfg.squared_std)
    ppo = PPO(policy, cfg, n)
    with torch.inference_mode():
        for _ in range(cfg.num_steps):
            obs = torch.randn(n, 3)
            ppo.act(obs)
            ppo.process_env_step(obs[:, 0], torch.zeros(n, dtype=torch.bool), torch.zeros(n, dtype=torch.bool), obs)
        ppo.compute_returns(torch.randn(n, 3))
    return ppo


def test_update_changes_parameters_and_clears_storage():
    ppo = _filled_ppo(PPOConfig(num_steps=4))
    before = [p.detach().clone() for p in ppo.policy.parameters()]
    stats = ppo.update()
    assert all(math.isfinite(v) for v in stats.values())
    assert any(not torch.equal(a, b) for a, b in zip(before, ppo.policy.parameters(), strict=False))
    assert ppo.storage.step == 0


def test_adaptive_lr_steps_and_bounds():
    ppo = _filled_ppo(PPOConfig(num_steps=2))
    ppo._adapt_lr(1.0)  # far above 2 * desired_kl
    assert ppo.learning_rate == pytest.approx(3e-4 / 1.5)
    assert ppo.optimizer.param_groups[0]["lr"] == pytest.approx(3e-4 / 1.5)
    for _ in range(100):
        ppo._adapt_lr(1e-6)
    assert ppo.learning_rate == pytest.approx(1e-2)


def test_fixed_schedule_keeps_lr():
    ppo = _filled_ppo(PPOConfig(num_steps=2, schedule="fixed", learning_rate=1e-3))
    ppo.update()
    assert ppo.learning_rate == 1e-3


def _ppo_with_fill(schedule="adaptive"):
    torch.manual_seed(0)
    policy = ActorCritic(5, 3, PolicyConfig(actor_hidden=(8,), critic_hidden=(8,)))
    ppo = PPO(policy, PPOConfig(num_steps=4, num_minibatches=2, num_epochs=2, schedule=schedule), num_envs=6)

    def fill():
        for _ in range(4):
            obs = torch.randn(6, 5)
            ppo.act(obs)
            ppo.process_env_step(torch.randn(6), torch.zeros(6, dtype=torch.bool), torch.zeros(6, dtype=torch.bool),
                                 obs)
        ppo.compute_returns(torch.randn(6, 5))

    return policy, ppo, fill


def test_critic_only_update_leaves_the_actor_and_std_exactly_and_holds_the_lr():
    policy, ppo, fill = _ppo_with_fill()
    fill()
    ppo.update()  # a normal update first: Adam now has moments for every actor weight
    actor = {k: v.clone() for k, v in policy.state_dict().items() if not k.startswith("critic")}
    critic = {k: v.clone() for k, v in policy.state_dict().items() if k.startswith("critic")}
    lr = ppo.learning_rate
    fill()
    out = ppo.update(critic_only=True)
    state = policy.state_dict()
    assert all(torch.equal(state[k], v) for k, v in actor.items())  # log_std included
    assert any(not torch.equal(state[k], v) for k, v in critic.items())
    assert ppo.learning_rate == lr and out["value"] > 0
    fill()
    ppo.update()  # and a normal update moves the actor again
    assert any(not torch.equal(policy.state_dict()[k], v) for k, v in actor.items())



def test_demo_term_adds_weight_times_eq17_mse_to_the_loss():
    """The same rollout and start updated without and with the demo term: only the actor differs, the logged
    term is eq 17's MSE at the start (one repeated pair, so any draw gives it), and a large weight pulls the
    mean towards the demo action."""
    import copy

    from dexteach.rl import bc_loss

    policy, ppo, fill = _ppo_with_fill(schedule="fixed")
    ppo.cfg.num_epochs, ppo.cfg.num_minibatches, ppo.cfg.max_grad_norm = 1, 1, 1e9  # no clip coupling
    d_obs, d_act = torch.randn(1, 5).expand(7, 5), torch.full((7, 3), 0.7)
    fill()
    start, opt, storage = copy.deepcopy(policy.state_dict()), copy.deepcopy(ppo.optimizer.state_dict()), \
        copy.deepcopy(ppo.storage)
    with torch.no_grad():
        mse0 = float(bc_loss(policy, d_obs, d_act))
    torch.manual_seed(3)
    plain = ppo.update()
    after_plain = copy.deepcopy(policy.state_dict())
    policy.load_state_dict(start)
    ppo.optimizer.load_state_dict(opt)
    ppo.storage = storage
    torch.manual_seed(3)
    out = ppo.update(demo=(d_obs, d_act, 1e3, 4))
    assert "bc_aux" not in plain and out["bc_aux"] == pytest.approx(mse0, rel=1e-6)
    after = policy.state_dict()
    assert all(torch.equal(after[k], after_plain[k]) for k in after if k.startswith("critic"))
    assert any(not torch.equal(after[k], after_plain[k]) for k in after if not k.startswith("critic"))
    with torch.no_grad():
        assert float(bc_loss(policy, d_obs, d_act)) < mse0
    fill()
    assert "bc_aux" not in ppo.update(critic_only=True, demo=(d_obs, d_act, 1e3, 4))


def test_bounds_loss_by_hand():
    from dexteach.rl.ppo import bounds_loss

    mu = torch.tensor([[1.5, -3.0, 0.2], [0.9, -1.0, 2.0]])
    # per sample: 0.5^2 + 2^2 + 0 = 4.25 and 0 + 0 + 1 = 1; mean 2.625
    assert bounds_loss(mu).item() == pytest.approx(2.625)


def test_bounds_coef_pulls_means_back_into_the_box():
    obs, drop = torch.randn(64, 3), {}
    for coef in (0.0, 0.1):
        ppo = _filled_ppo(PPOConfig(num_steps=4, bounds_coef=coef, schedule="fixed", learning_rate=1e-2))
        with torch.no_grad():
            ppo.policy.actor[-1].bias.fill_(3.0)  # every mean far beyond +1
            before = ppo.policy.mean(obs).mean().item()
        stats = ppo.update()
        with torch.no_grad():
            drop[coef] = before - ppo.policy.mean(obs).mean().item()
        assert ("bounds" in stats) == (coef > 0)  # logged only when on
    assert drop[0.1] > drop[0.0] + 0.05  # the same rollout and seed: the penalty pulls the means in


def test_target_kl_stops_the_update_at_the_first_step_past_it(monkeypatch):
    import dexteach.rl.ppo as ppo_module

    seen: list[float] = []
    real_kl = ppo_module.gaussian_kl

    def recording_kl(*args):
        kl = real_kl(*args)
        seen.append(float(kl))
        return kl

    monkeypatch.setattr(ppo_module, "gaussian_kl", recording_kl)
    cfg = PPOConfig(num_steps=4, schedule="fixed", learning_rate=1e-2, num_epochs=5, num_minibatches=4)
    torch.manual_seed(5)
    full = _filled_ppo(cfg).update()
    kls = list(seen)
    assert "steps" not in full and len(kls) == 20  # off: every step taken, nothing logged
    # a bar that the first steps pass under: the update must stop right before the first pre-step KL above it
    target = max(kls[:3]) * 1.0001
    expected = next(j for j, v in enumerate(kls) if v > target)
    assert 3 <= expected < 20
    seen.clear()
    torch.manual_seed(5)
    cut = _filled_ppo(PPOConfig(**{**cfg.__dict__, "target_kl": target})).update()
    assert cut["steps"] == expected and seen[:expected] == pytest.approx(kls[:expected])
    assert len(seen) == expected + 1  # the KL past the bar is measured, its step is not taken
    # a critic-only update (the critic warm-up) never stops early, even under a bar every KL is above
    seen.clear()
    assert "steps" not in _filled_ppo(PPOConfig(**{**cfg.__dict__, "target_kl": -1.0})).update(critic_only=True)
    assert len(seen) == 20


def _set_grads(ppo: PPO, actor: float, critic: float) -> None:
    """Every gradient zero but one entry of the actor's first weight (`actor`) and of the critic's (`critic`)."""
    for p in ppo.policy.parameters():
        p.grad = torch.zeros_like(p)
    ppo.policy.actor[0].weight.grad[0, 0] = actor
    ppo.policy.critic[0].weight.grad[0, 0] = critic


def _group_norm(params) -> float:
    return math.sqrt(sum(float(p.grad.pow(2).sum()) for p in params))


@pytest.mark.parametrize(("mode", "norms", "actor_after", "critic_after"),
                         [("global", {"grad_norm": 5.0}, 0.6, 0.8),  # 3-4-5: both scaled by 1/5
                          ("separate", {"grad_norm_actor": 3.0, "grad_norm_critic": 4.0}, 1.0, 1.0)])
def test_grad_clip_by_hand(mode, norms, actor_after, critic_after):
    ppo = _filled_ppo(PPOConfig(num_steps=2, grad_clip=mode, max_grad_norm=1.0))
    _set_grads(ppo, 3.0, 4.0)
    out = ppo._clip_gradients()
    assert {k: float(v) for k, v in out.items()} == pytest.approx(norms)
    assert _group_norm(ppo.policy.policy_parameters()) == pytest.approx(actor_after)
    assert _group_norm(ppo.policy.value_parameters()) == pytest.approx(critic_after)
    # the two groups cover every parameter once: log_std with the actor
    groups = [*ppo.policy.policy_parameters(), *ppo.policy.value_parameters()]
    assert {id(p) for p in groups} == {id(p) for p in ppo.policy.parameters()} and len(groups) == len(
        list(ppo.policy.parameters()))
    assert any(p is ppo.policy.log_std for p in ppo.policy.policy_parameters())


def test_update_logs_the_norms_before_the_clip():
    """A value loss weighted 10^4: the one global norm is the critic's; clipped apart, each group reports its own
    (the critic's far above the actor's), and the clipped step still moves the actor."""
    obs, logged = torch.randn(64, 3), {}
    for mode in ("global", "separate"):
        ppo = _filled_ppo(PPOConfig(num_steps=4, value_coef=1e4, grad_clip=mode, schedule="fixed"))
        with torch.no_grad():
            before = ppo.policy.mean(obs).clone()
        logged[mode] = ppo.update()
        with torch.no_grad():
            assert not torch.equal(ppo.policy.mean(obs), before)
    assert logged["global"]["grad_norm"] > 100
    assert logged["separate"]["grad_norm_critic"] > 100 * logged["separate"]["grad_norm_actor"] > 0
    assert "grad_norm" not in logged["separate"] and "grad_norm_actor" not in logged["global"]


def test_separate_clip_keeps_the_critic_warmup_off_the_actor():
    policy, ppo, fill = _ppo_with_fill()
    ppo.cfg.grad_clip = "separate"
    fill()
    ppo.update()
    actor = {k: v.clone() for k, v in policy.state_dict().items() if not k.startswith("critic")}
    fill()
    out = ppo.update(critic_only=True)
    assert all(torch.equal(policy.state_dict()[k], v) for k, v in actor.items())
    assert out["grad_norm_actor"] == 0.0 and out["grad_norm_critic"] > 0


def test_running_mean_std_merges_batches_by_hand():
    from dexteach.rl.ppo import RunningMeanStd

    rms = RunningMeanStd(torch.device("cpu"))
    rms.update(torch.tensor([1.0, 2.0, 3.0]))
    assert (float(rms.mean), float(rms.var), float(rms.count)) == pytest.approx((2.0, 2.0 / 3.0, 3.0))
    rms.update(torch.tensor([[4.0], [5.0]]))  # 1..5: mean 3, population variance 2
    assert (float(rms.mean), float(rms.var), float(rms.count)) == pytest.approx((3.0, 2.0, 5.0))
    x = torch.tensor([3.0, 3.0 + math.sqrt(2.0)])
    assert rms.normalise(x).tolist() == pytest.approx([0.0, 1.0], abs=1e-6)
    assert rms.denormalise(rms.normalise(x)).tolist() == pytest.approx(x.tolist())


def _value_norm_ppo(value_norm: bool, reward_scale: float) -> PPO:
    torch.manual_seed(3)
    cfg = PPOConfig(num_steps=4, value_norm=value_norm, schedule="fixed")
    policy = ActorCritic(3, 2, PolicyConfig(actor_hidden=(16,), critic_hidden=(16,)))
    ppo = PPO(policy, cfg, 8)
    with torch.inference_mode():
        for _ in range(4):
            obs = torch.randn(8, 3)
            ppo.act(obs)
            ppo.process_env_step(reward_scale * (1.0 + obs[:, 0].abs()), torch.zeros(8, dtype=torch.bool),
                                 torch.zeros(8, dtype=torch.bool), obs)
        ppo.compute_returns(torch.randn(8, 3))
    return ppo


def test_value_norm_learns_standardised_targets_and_stores_reward_units():
    plain, normed = _value_norm_ppo(False, 1000.0), _value_norm_ppo(True, 1000.0)
    returns = normed.storage.returns.clone()
    # before any update the moments are (0, 1): stored values are the critic's raw output, as without the option
    assert torch.allclose(normed.storage.values, plain.storage.values)
    out_plain, out_normed = plain.update(), normed.update()
    assert float(normed.value_norm.mean) == pytest.approx(float(returns.mean()), rel=1e-5)
    assert float(normed.value_norm.var) == pytest.approx(float(returns.var(unbiased=False)), rel=1e-4)
    assert out_plain["value"] > 1e5 and out_normed["value"] < 10  # returns of ~10^3 against standardised ones
    # act() and the GAE bootstrap see the critic's output in reward units: x std + mean
    obs = torch.randn(8, 3)
    with torch.inference_mode():
        raw = normed.policy.value(obs)
        normed.act(obs)
    expected = raw.double() * normed.value_norm.std() + normed.value_norm.mean
    assert torch.allclose(normed.storage.values[0], expected.float())
    assert torch.allclose(normed._value(obs), expected.float())


def test_value_norm_moments_survive_a_checkpoint_and_a_missing_one_is_one_line():
    from dexteach.errors import DexteachError

    ppo = _value_norm_ppo(True, 5.0)
    ppo.update()
    state = ppo.state_dict()
    fresh = _value_norm_ppo(True, 1.0)
    fresh.load_state_dict(state)
    assert float(fresh.value_norm.mean) == float(ppo.value_norm.mean) != 0.0
    assert float(fresh.value_norm.count) == float(ppo.value_norm.count) == 32.0
    assert "value_norm" not in _value_norm_ppo(False, 1.0).state_dict()
    for bad in ({}, {"value_norm": {"mean": torch.tensor(1.0)}},
                {"value_norm": {"mean": torch.tensor(float("nan")), "var": torch.tensor(1.0),
                                "count": torch.tensor(2.0)}}):
        state = {**_value_norm_ppo(False, 1.0).state_dict(), **bad}
        with pytest.raises(DexteachError, match="value-normaliser"):
            _value_norm_ppo(True, 1.0).load_state_dict(state)
