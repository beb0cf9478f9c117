"""Differential test of our PPO against rsl-rl-lib 5.5.1 (optional: ``pip install -e .[rsl]``; skipped without it).

Both learners get the same networks (our initial weights copied into rsl-rl's ``MLPModel``s, layer by layer; its
``GaussianDistribution(std_type="log")`` holds a learned log-std vector like ours), the same config and the same
rollout, driven through each one's public act / process_env_step / compute_returns / update. They must agree on
what they store, the GAE returns and normalised advantages, the reported losses, the gradients and the updated
parameters. One minibatch (the whole batch), so minibatch sampling cannot differ; fixed learning rate, so neither
adapts it. Our `PPO.act` / `compute_returns` run under ``torch.no_grad`` themselves, so what they store carries no
autograd graph with or without the caller's ``torch.inference_mode`` (`Trainer` uses it); rsl-rl detaches inside
``act``. Both give the same update either way (test_rollout_outside_inference_mode_matches).

Known differences, kept out of the matched cases and pinned by their own tests:

- gradient clipping: we clip the global norm over actor + critic + log-std together, rsl-rl clips the actor (with
  its std) and the critic separately, each to ``max_grad_norm``. Once a norm exceeds the bound the clipped
  gradients (and so the Adam steps) differ; the matched cases keep every norm below the bound, so neither clips.
- timeouts: rsl-rl bootstraps a timeout with gamma * V(s_t) of the step's own observation, we with
  gamma * V(final_obs); the rollouts here have terminations only.
- value clipping: rsl-rl reuses the ratio clip range, so ``value_clip`` is only compared at ``value_clip == clip``.
"""

import contextlib

import pytest
import torch
from torch import nn

from dexteach.rl import PPO, ActorCritic, PolicyConfig, PPOConfig, compute_gae

pytest.importorskip("rsl_rl")
tensordict = pytest.importorskip("tensordict")  # an rsl-rl dependency
rsl_algorithms = pytest.importorskip("rsl_rl.algorithms")
rsl_models = pytest.importorskip("rsl_rl.models")
rsl_modules = pytest.importorskip("rsl_rl.modules")
rsl_storage = pytest.importorskip("rsl_rl.storage")

OBS, ACT, HIDDEN = 12, 4, (32, 32)
STEPS, ENVS = 8, 16
INIT_STD, CLIP, VALUE_COEF, LR = 0.8, 0.2, 1.0, 1e-2
GAMMA, LAM = 0.96, 0.95
# obs / reward scales of the matched rollouts: every gradient norm stays below max_grad_norm = 1 (about 0.5-0.6)
OBS_SCALE, REWARD_SCALE = 0.3, 0.1
TOL = 1e-5
GROUPS = {"actor": ["policy"], "critic": ["policy"]}
# our nn.Sequential index -> rsl_rl MLP index; both are Linear, ELU, Linear, ELU, Linear
LINEARS = {0: 0, 2: 2, 4: 4}


def _td(obs: torch.Tensor):
    return tensordict.TensorDict({"policy": obs}, batch_size=[obs.shape[0]])


def _param_pairs(policy: ActorCritic, rsl) -> list[tuple[str, nn.Parameter, nn.Parameter]]:
    """Every trainable parameter of ours with its rsl-rl counterpart, mapped explicitly."""
    pairs = [("log_std", policy.log_std, rsl.actor.distribution.log_std_param)]
    for net, ours_seq, rsl_mlp in (("actor", policy.actor, rsl.actor.mlp), ("critic", policy.critic, rsl.critic.mlp)):
        for i, j in LINEARS.items():
            assert isinstance(ours_seq[i], nn.Linear) and isinstance(rsl_mlp[j], nn.Linear)
            pairs.append((f"{net}.{i}.weight", ours_seq[i].weight, rsl_mlp[j].weight))
            pairs.append((f"{net}.{i}.bias", ours_seq[i].bias, rsl_mlp[j].bias))
    assert len(pairs) == len(list(policy.parameters()))
    rsl_params = [*rsl.actor.parameters(), *rsl.critic.parameters()]
    assert {id(p) for _, _, p in pairs} == {id(p) for p in rsl_params}  # nothing trainable left unmapped
    return pairs


def _make_pair(max_grad_norm: float = 1.0, value_clip: float | None = None, epochs: int = 1, seed: int = 0):
    """Our PPO and an rsl-rl PPO with identical weights and hyper-parameters."""
    torch.manual_seed(seed)
    pcfg = PolicyConfig(actor_hidden=HIDDEN, critic_hidden=HIDDEN, activation="elu", init_std=INIT_STD)
    policy = ActorCritic(OBS, ACT, pcfg, squared_std=False)
    cfg = PPOConfig(
        mode="default",
        gamma=GAMMA,
        lam=LAM,
        learning_rate=LR,
        num_steps=STEPS,
        num_minibatches=1,
        num_epochs=epochs,
        clip=CLIP,
        value_coef=VALUE_COEF,
        entropy_coef=0.0,
        max_grad_norm=max_grad_norm,
        value_clip=value_clip,
        schedule="fixed",
        normalize_advantages=True,
    )
    ours = PPO(policy, cfg, num_envs=ENVS)

    obs0 = _td(torch.zeros(ENVS, OBS))
    # std_type="log": std = exp(log_std_param), our parametrisation; its clamp to [log 1e-6, log 1e6] is inactive
    dist_cfg = {"class_name": rsl_modules.GaussianDistribution, "init_std": INIT_STD, "std_type": "log"}
    actor = rsl_models.MLPModel(obs0, GROUPS, "actor", ACT, HIDDEN, "elu", distribution_cfg=dist_cfg)
    critic = rsl_models.MLPModel(obs0, GROUPS, "critic", 1, HIDDEN, "elu")
    storage = rsl_storage.RolloutStorage("rl", ENVS, STEPS, obs0, [ACT], device="cpu")
    assert value_clip in (None, CLIP), "rsl-rl clips the value with clip_param"
    rsl = rsl_algorithms.PPO(
        actor,
        critic,
        storage,
        num_learning_epochs=epochs,
        num_mini_batches=1,
        clip_param=CLIP,
        gamma=GAMMA,
        lam=LAM,
        value_loss_coef=VALUE_COEF,
        entropy_coef=0.0,
        learning_rate=LR,
        max_grad_norm=max_grad_norm,
        use_clipped_value_loss=value_clip is not None,
        schedule="fixed",
        normalize_advantage_per_mini_batch=False,  # whole-batch normalisation, like ours
        device="cpu",
    )
    with torch.no_grad():
        for _, ours_p, rsl_p in _param_pairs(policy, rsl):
            rsl_p.copy_(ours_p)
    return ours, rsl


def _rollout(
    ours: PPO, rsl, obs_scale: float = OBS_SCALE, reward_scale: float = REWARD_SCALE, ours_no_grad: bool = True
) -> None:
    """Drive both through the same rollout (same obs, rewards, terminations and, via the seed, the same actions).

    Our side runs under ``torch.inference_mode`` as `Trainer` runs it, or without it when ``ours_no_grad`` is False.
    """
    g = torch.Generator().manual_seed(1)
    ours_mode = torch.inference_mode if ours_no_grad else contextlib.nullcontext
    obs = obs_scale * torch.randn(ENVS, OBS, generator=g)
    for t in range(STEPS):
        torch.manual_seed(1000 + t)
        with ours_mode():
            a_ours = ours.act(obs)
        torch.manual_seed(1000 + t)
        a_rsl = rsl.act(_td(obs))
        assert torch.allclose(a_ours, a_rsl, atol=1e-6)
        rewards = reward_scale * torch.randn(ENVS, generator=g)
        terminated = torch.rand(ENVS, generator=g) < 0.2
        if t == STEPS - 1:
            terminated[0] = True  # a done on the last step as well
        next_obs = obs_scale * torch.randn(ENVS, OBS, generator=g)
        with ours_mode():
            ours.process_env_step(rewards, terminated, torch.zeros_like(terminated), next_obs)
        rsl.process_env_step(_td(next_obs), rewards, terminated, {})  # no "time_outs": terminations only
        obs = next_obs
    with ours_mode():
        ours.compute_returns(obs)
    rsl.compute_returns(_td(obs))


def _assert_storages_match(ours: PPO, rsl) -> None:
    s, st = ours.storage, rsl.storage
    assert torch.equal(s.obs, st.observations["policy"])
    assert torch.equal(s.dones, st.dones[..., 0].float())
    close = {
        "actions": (s.actions, st.actions),
        "log_probs": (s.log_probs, st.actions_log_prob[..., 0]),
        "values": (s.values, st.values[..., 0]),
        "mean": (s.mu, st.distribution_params[0]),
        "std": (s.kl_std, st.distribution_params[1]),  # default mode: kl_std is the policy std
        "rewards": (s.rewards, st.rewards[..., 0]),
        "returns": (s.returns, st.returns[..., 0]),
    }
    for name, (a, b) in close.items():
        assert torch.allclose(a, b, atol=TOL, rtol=TOL), name
    # rsl-rl normalises in compute_returns, we at the start of update; same formula (unbiased std + 1e-8)
    adv = (s.advantages - s.advantages.mean()) / (s.advantages.std() + 1e-8)
    assert torch.allclose(adv, st.advantages[..., 0], atol=TOL, rtol=TOL)


def _grad_norm(pairs, critic: bool | None = None) -> torch.Tensor:
    grads = [p.grad.flatten() for name, p, _ in pairs if critic is None or name.startswith("critic") == critic]
    return torch.cat(grads).norm()


def _clip_fractions(ours: PPO) -> tuple[float, float]:
    """Fractions of the stored batch whose ratio / value have left the clip range under the current policy."""
    s = ours.storage
    with torch.no_grad():
        logp, _, values, _ = ours.policy.evaluate(s.flat("obs"), s.flat("actions"))
    ratio = (logp - s.flat("log_probs")).exp()
    ratio_out = ((ratio - 1.0).abs() > CLIP).float().mean().item()
    value_out = ((values - s.flat("values")).abs() > CLIP).float().mean().item()
    return ratio_out, value_out


def _update_and_compare(ours: PPO, rsl) -> list[tuple[str, nn.Parameter, nn.Parameter]]:
    pairs = _param_pairs(ours.policy, rsl)
    before = [p.detach().clone() for _, p, _ in pairs]
    _rollout(ours, rsl)
    _assert_storages_match(ours, rsl)

    out_ours, out_rsl = ours.update(), rsl.update()

    for key in ("surrogate", "value", "entropy"):
        assert out_ours[key] == pytest.approx(out_rsl[key], abs=TOL, rel=TOL), key
    assert out_ours["learning_rate"] == rsl.learning_rate == LR
    assert _grad_norm(pairs) < 0.99  # neither clipped (the two schemes differ once they do), last epoch at least
    for (name, ours_p, rsl_p), old in zip(pairs, before, strict=True):
        assert torch.allclose(ours_p.grad, rsl_p.grad, atol=TOL, rtol=1e-4), f"grad {name}"
        assert torch.allclose(ours_p, rsl_p, atol=TOL, rtol=0), name
        assert not torch.allclose(ours_p, old, atol=LR / 10, rtol=0), f"{name} did not move"
    return pairs


def test_gae_returns_match():
    ours, rsl = _make_pair()
    g = torch.Generator().manual_seed(7)
    rewards = torch.randn(STEPS, ENVS, generator=g)
    values = torch.randn(STEPS, ENVS, generator=g)
    dones = torch.rand(STEPS, ENVS, generator=g) < 0.25
    dones[-1, :3] = True
    last_obs = torch.randn(ENVS, OBS, generator=g)
    st = rsl.storage
    st.rewards.copy_(rewards[..., None])
    st.values.copy_(values[..., None])
    st.dones.copy_(dones[..., None])
    rsl.compute_returns(_td(last_obs))  # bootstraps with rsl-rl's critic: the same weights as ours
    with torch.no_grad():
        last_values = ours.policy.value(last_obs)
        assert torch.allclose(last_values, rsl.critic(_td(last_obs))[:, 0], atol=TOL)
    adv, ret = compute_gae(rewards, values, dones.float(), last_values, GAMMA, LAM)
    assert torch.allclose(ret, st.returns[..., 0], atol=TOL, rtol=TOL)
    norm_adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    assert torch.allclose(norm_adv, st.advantages[..., 0], atol=TOL, rtol=TOL)


@pytest.mark.parametrize("value_clip", [None, CLIP], ids=["no-value-clip", "value-clip"])
def test_one_update_matches(value_clip):
    # one epoch starts at the rollout policy: ratio = 1 and V = V_old, so neither clip range is reached yet
    # (value clipping is then a no-op); the two-epoch test below reaches both
    ours, rsl = _make_pair(max_grad_norm=1.0, value_clip=value_clip)
    _update_and_compare(ours, rsl)
    if value_clip is not None:
        # where the second epoch of test_two_epochs_match_with_ratio_and_value_clipping starts
        ratio_out, value_out = _clip_fractions(ours)
        assert ratio_out > 0.0 and value_out > 0.0


def test_two_epochs_match_with_ratio_and_value_clipping():
    # two full-batch epochs: the second one clips ratios and values (see test_one_update_matches[value-clip]);
    # each library permutes the batch its own way, which only reorders the sums of the batch means
    ours, rsl = _make_pair(max_grad_norm=1.0, value_clip=CLIP, epochs=2)
    _update_and_compare(ours, rsl)


def test_gradient_clipping_is_global_here_per_model_in_rsl_rl():
    """With clipping active the clipped gradients differ; each side follows its own rule from the same raw grads."""
    runs = []
    for max_norm in (1e9, 1.0):  # unclipped (raw gradients), then clipped at 1
        ours, rsl = _make_pair(max_grad_norm=max_norm)
        _rollout(ours, rsl, obs_scale=1.0, reward_scale=3.0)  # the critic's gradient norm is well above 1
        ours.update()
        rsl.update()
        runs.append(_param_pairs(ours.policy, rsl))
    raw_pairs, pairs = runs
    for name, ours_p, rsl_p in raw_pairs:
        assert torch.allclose(ours_p.grad, rsl_p.grad, atol=TOL, rtol=1e-4), f"raw grad {name}"
    raw = {name: ours_p.grad for name, ours_p, _ in raw_pairs}
    total, actor, critic = _grad_norm(raw_pairs), _grad_norm(raw_pairs, False), _grad_norm(raw_pairs, True)
    assert critic > 2.0

    def coef(norm: torch.Tensor) -> torch.Tensor:  # torch.nn.utils.clip_grad_norm_'s factor
        return torch.clamp(1.0 / (norm + 1e-6), max=1.0)

    for name, ours_p, rsl_p in pairs:
        own = critic if name.startswith("critic") else actor
        assert torch.allclose(ours_p.grad, raw[name] * coef(total), atol=1e-7, rtol=1e-4), f"ours {name}"
        assert torch.allclose(rsl_p.grad, raw[name] * coef(own), atol=1e-7, rtol=1e-4), f"rsl-rl {name}"
    # so they disagree: rsl-rl's critic gradient has norm 1, ours critic / total
    rsl_critic = torch.cat([q.grad.flatten() for name, _, q in pairs if name.startswith("critic")]).norm()
    assert rsl_critic.item() == pytest.approx(1.0, rel=1e-4)
    assert _grad_norm(pairs, True).item() == pytest.approx((critic / total).item(), rel=1e-4)
    assert (critic / total).item() < 0.99
    # the steps differ too (Adam's first step is nearly scale-free, so mostly where a gradient is tiny)
    assert max((p - q).abs().max().item() for _, p, q in pairs) > 10 * TOL


def test_rollout_outside_inference_mode_matches():
    # PPO.act / compute_returns run without autograd themselves, so a caller without inference_mode gets the same
    ours, rsl = _make_pair(max_grad_norm=1e9)
    _rollout(ours, rsl, ours_no_grad=False)
    ours.update()
    rsl.update()
    for name, ours_p, rsl_p in _param_pairs(ours.policy, rsl):
        assert torch.allclose(ours_p.grad, rsl_p.grad, atol=TOL, rtol=1e-4), f"grad {name}"
