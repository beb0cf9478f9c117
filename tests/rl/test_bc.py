import pytest
import torch

from dexteach.rl import ActorCritic, BCConfig, BehaviourCloning, PolicyConfig, bc_loss


def test_bc_lowers_mse_and_touches_only_the_actor():
    torch.manual_seed(0)
    policy = ActorCritic(4, 2, PolicyConfig(actor_hidden=(32,), critic_hidden=(32,)))
    obs = torch.randn(256, 4)
    actions = torch.tanh(obs[:, :2] - 0.5 * obs[:, 2:])
    critic = [p.clone() for p in policy.critic.parameters()]
    log_std = policy.log_std.detach().clone()
    bc = BehaviourCloning(policy, BCConfig(minibatch_size=32, learning_rate=3e-3, std="keep"))
    stats = bc.fit(obs, actions, epochs=20)
    assert stats["loss_after"] < 0.3 * stats["loss_before"]
    assert stats["steps"] == 20 * 8
    assert bc_loss(policy, obs, actions).item() == stats["loss_after"]
    assert all(torch.equal(a, b) for a, b in zip(critic, policy.critic.parameters(), strict=False))
    assert torch.equal(log_std, policy.log_std)


def test_more_epochs_fit_closer():
    def run(epochs):
        torch.manual_seed(0)
        policy = ActorCritic(4, 2, PolicyConfig(actor_hidden=(32,), critic_hidden=(32,)))
        obs = torch.randn(128, 4)
        return BehaviourCloning(policy, BCConfig(minibatch_size=32)).fit(obs, obs[:, :2], epochs)["loss_after"]

    assert run(10) < run(1)


def _linear_policy(squared_std=False):
    """A policy whose mean is exactly 0 (zero output layer): the residual is then minus the demo action."""
    torch.manual_seed(0)
    policy = ActorCritic(3, 2, PolicyConfig(actor_hidden=(8,), critic_hidden=(8,), init_std=0.8), squared_std)
    torch.nn.init.zeros_(policy.actor[-1].weight)
    torch.nn.init.zeros_(policy.actor[-1].bias)
    return policy


@pytest.mark.parametrize("squared_std", [False, True])
def test_residual_std_is_the_rms_residual_clamped_to_min_and_current(squared_std):
    policy = _linear_policy(squared_std)
    obs = torch.zeros(4, 3)
    # per dimension: RMS of (0.3, -0.3, 0.3, -0.3) = 0.3, and of (0.01, 0, -0.01, 0) = 0.00707 -> std_min 0.05
    actions = torch.tensor([[0.3, 0.01], [-0.3, 0.0], [0.3, -0.01], [-0.3, 0.0]])
    bc = BehaviourCloning(policy, BCConfig(std="residual", std_min=0.05, learning_rate=1e-12))
    stats = bc.fit(obs, actions, epochs=1)
    assert torch.allclose(policy.std(), torch.tensor([0.3, 0.05]), atol=1e-5)
    assert stats["std_after"] == pytest.approx(0.175, abs=1e-5)
    # never raised above the current std: with a current std of 0.1 the 0.3 dimension stays at 0.1
    policy.set_std(torch.tensor([0.1, 0.1]))
    bc.fit(obs, actions, epochs=1)
    assert torch.allclose(policy.std(), torch.tensor([0.1, 0.05]), atol=1e-5)


def test_keep_std_is_eq_17_as_printed():
    policy = _linear_policy()
    before = policy.log_std.detach().clone()
    stats = BehaviourCloning(policy, BCConfig(std="keep")).fit(torch.zeros(4, 3), torch.ones(4, 2), epochs=3)
    assert torch.equal(policy.log_std, before) and "std_after" not in stats


def test_bad_std_min_is_one_line():
    from dexteach.errors import DexteachError
    from dexteach.rl.config import TrainConfig, validate

    cfg = TrainConfig()
    cfg.bc.std_min = 0.0
    with pytest.raises(DexteachError, match="bc.std_min"):
        validate(cfg)


def test_std_scale_multiplies_the_residual_before_the_clamp_and_does_not_compound():
    policy = _linear_policy()
    obs = torch.zeros(4, 3)
    # RMS residuals 0.3 and 0.1; x 0.5 -> 0.15 and 0.05 -> std_min 0.06 lifts the second
    actions = torch.tensor([[0.3, 0.1], [-0.3, -0.1], [0.3, 0.1], [-0.3, -0.1]])
    bc = BehaviourCloning(policy, BCConfig(std="residual", std_min=0.06, std_scale=0.5, learning_rate=1e-12))
    bc.fit(obs, actions, epochs=1)
    assert torch.allclose(policy.std(), torch.tensor([0.15, 0.06]), atol=1e-5)
    bc.fit(obs, actions, epochs=1)  # a replay on the same pairs: the same std, not a quarter of the residual
    assert torch.allclose(policy.std(), torch.tensor([0.15, 0.06]), atol=1e-5)


@pytest.mark.parametrize("value", [0.0, 1.5, -1.0])
def test_bad_std_scale_is_one_line(value):
    from dexteach.errors import DexteachError
    from dexteach.rl.config import TrainConfig, validate

    cfg = TrainConfig()
    cfg.bc.std_scale = value
    with pytest.raises(DexteachError, match="bc.std_scale"):
        validate(cfg)
