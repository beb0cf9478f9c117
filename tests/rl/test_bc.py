import torch

from dexteach.rl import ActorCritic, BCConfig, BehaviourCloning, PolicyConfig, bc_loss


def test_bc_lowers_mse_and_touches_only_the_actor():
    torch.manual_seed(0)
    policy = ActorCritic(4, 2, PolicyConfig(actor_hidden=(32,), critic_hidden=(32,)))
    obs = torch.randn(256, 4)
    actions = torch.tanh(obs[:, :2] - 0.5 * obs[:, 2:])
    critic = [p.clone() for p in policy.critic.parameters()]
    log_std = policy.log_std.detach().clone()
    bc = BehaviourCloning(policy, BCConfig(minibatch_size=32, learning_rate=3e-3))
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
