"""dexteach.rl.run: a run dir read back (config, policy), a policy evaluated, the normalised return."""

import pytest
import torch

from dexteach.errors import DexteachError
from dexteach.rl import ToyVecEnv, Trainer, save_npz, toy_demos
from dexteach.rl.actor_critic import ActorCritic
from dexteach.rl.run import actor, evaluate, load_policy, load_run, normalised_return, thread_counts
from dexteach.threads import available_cores


@pytest.mark.parametrize(
    ("returns", "lengths", "reward_range", "expected"),
    [
        ((3.0, 1.0), (3.0, 2.0), (0.0, 2.0), 0.375),  # per step 1 and 0.5, mean 0.75, / 2
        ((3.0, 1.0), (3.0, 2.0), (-1.0, 1.0), 0.875),  # (0.75 + 1) / 2
        ((2.0,), (0.0,), (0.0, 4.0), 0.5),  # a length below 1 counts as 1
        ((), (), (0.0, 1.0), None),  # no episodes yet
        ((1.0,), (1.0,), (1.0, 1.0), None),  # no range to normalise by
    ],
)
def test_normalised_return_by_hand(returns, lengths, reward_range, expected):
    assert normalised_return(returns, lengths, reward_range) == expected


def test_thread_counts_by_hand(cfg_factory):
    cfg = cfg_factory("ppo", num_envs=4)
    small = ActorCritic(10, 2, cfg.policy)  # far under a million actor parameters
    assert thread_counts(cfg, small) == (1, 1)
    cfg.torch_threads, cfg.rollout_threads = 3, 0
    assert thread_counts(cfg, small) == (3, 1)  # a small actor's rollouts stay on one thread
    cfg.torch_threads, cfg.rollout_threads = 0, 0
    cfg.policy.actor_hidden = [1024, 1024]  # 10*1024 + 1024*1024 + 1024*2 + biases > 1 M
    big = ActorCritic(10, 2, cfg.policy)
    assert thread_counts(cfg, big) == (available_cores(), available_cores())
    cfg.rollout_threads = 2
    assert thread_counts(cfg, big) == (available_cores(), 2)


def test_trainer_metric_is_the_shared_normalised_return(cfg_factory):
    tr = Trainer(cfg_factory("ppo", num_envs=4), ToyVecEnv(4, max_episode_steps=3))
    m = tr.iterate()
    per_step = [r / n for r, n in zip(tr.ep_returns, tr.ep_lengths, strict=True)]
    assert len(per_step) > 0  # 3-step episodes finish within an iteration
    assert m["normalised_return"] == pytest.approx(sum(per_step) / len(per_step))  # toy range (0, 1)
    assert m["normalised_return"] == normalised_return(tr.ep_returns, tr.ep_lengths, ToyVecEnv.reward_range)


def _zero(obs: torch.Tensor) -> torch.Tensor:
    return torch.zeros(obs.shape[0], 2)


def test_evaluate_counts_what_a_hand_rollout_sees():
    by_hand = ToyVecEnv(2, seed=5, max_episode_steps=6)
    obs, total = by_hand.reset(), torch.zeros(2)
    for _ in range(6):  # zero actions never push the box home: both episodes run the full 6 steps
        obs, rew, term, trunc, _ = by_hand.step(_zero(obs))
        total += rew
    assert bool((term | trunc).all())
    got = evaluate(ToyVecEnv(2, seed=5, max_episode_steps=6), _zero, episodes=2)
    assert got.episodes == 2 and got.lengths == [6.0, 6.0]
    assert got.returns == pytest.approx(total.tolist())
    assert got.mean_return == pytest.approx(float(total.mean()))
    assert got.normalised_return == pytest.approx(float(total.mean()) / 6)
    assert got.success_rate == 0.0


class _FastAndSlow:
    """Env 0's episodes end after 1 step with reward 0; env 1's after 4 steps with reward 1 a step, a success."""

    num_envs, device, max_episode_steps, reward_range = 2, torch.device("cpu"), 4, (0.0, 1.0)

    def reset(self):
        self.t = torch.zeros(2)
        return torch.zeros(2, 1)

    def step(self, actions):
        self.t += 1
        done = self.t >= torch.tensor([1.0, 4.0])
        self.t[done] = 0
        success = done & torch.tensor([False, True])
        return torch.zeros(2, 1), torch.tensor([0.0, 1.0]), done, torch.zeros(2, dtype=torch.bool), {"success": success}


@pytest.mark.parametrize(("episodes", "returns", "lengths"), [
    (2, [0.0, 4.0], [1.0, 4.0]),  # one episode per env: the first two to finish would be env 0's, mean 0
    (3, [0.0, 0.0, 4.0], [1.0, 1.0, 4.0]),  # 3 over 2 envs: env 0 gives two, env 1 one
    (1, [0.0], [1.0]),
])
def test_evaluate_takes_each_envs_first_episodes_not_the_fastest(episodes, returns, lengths):
    got = evaluate(_FastAndSlow(), lambda o: torch.zeros(o.shape[0], 1), episodes=episodes)
    assert got.returns == returns and got.lengths == lengths
    assert got.success_rate == pytest.approx(returns.count(4.0) / episodes)
    assert got.normalised_return == pytest.approx(sum(r / n for r, n in zip(returns, lengths, strict=True)) / episodes)


class _Scripted:
    """Two envs with 3-step episodes and a success pattern per env and episode (row: steps 1-3)."""

    num_envs, device, max_episode_steps, reward_range = 2, torch.device("cpu"), 3, (0.0, 1.0)
    pattern = {0: [[False, True, False], [False, False, False]], 1: [[False, False, True]]}

    def reset(self):
        self.t, self.ep = 0, 0
        return torch.zeros(2, 1)

    def step(self, actions):
        t, ep = self.t, self.ep
        self.t = (t + 1) % 3
        self.ep += self.t == 0
        rows = [self.pattern[i][min(ep, len(self.pattern[i]) - 1)] for i in range(2)]
        success = torch.tensor([rows[0][t], rows[1][t]])
        return (torch.zeros(2, 1), torch.zeros(2), torch.full((2,), t == 2), torch.zeros(2, dtype=torch.bool),
                {"success": success})


def test_evaluate_counts_success_at_the_end_and_at_any_step():
    """Env 0: success at step 2 then lost (end 0, any 1), then an episode without (0, 0: the latch is cleared at
    the reset); env 1: success at its last step (1, 1). 3 episodes: env 0 gives two, env 1 one."""
    got = evaluate(_Scripted(), lambda o: torch.zeros(o.shape[0], 1), episodes=3)
    assert got.successes == [0.0, 0.0, 1.0] and got.successes_any == [1.0, 0.0, 1.0]
    assert got.success_rate == pytest.approx(1 / 3) and got.success_any_rate == pytest.approx(2 / 3)


def test_evaluate_a_real_task():
    from dexteach import make_vec

    env = make_vec("open_scissors", 2, seed=0)
    got = evaluate(env, lambda o: torch.zeros(o.shape[0], env.action_dim), episodes=2)
    lo, hi = env.reward_range
    per_step = [r / n for r, n in zip(got.returns, got.lengths, strict=True)]
    assert got.episodes == 2 and all(0 < n <= env.max_episode_steps for n in got.lengths)
    assert got.normalised_return == pytest.approx((sum(per_step) / 2 - lo) / (hi - lo))
    assert 0.0 <= got.normalised_return <= 1.0


def test_load_policy_gives_the_trained_weights(cfg_factory, tmp_path):
    tr = Trainer(cfg_factory("ppo", num_envs=4), ToyVecEnv(4), run_dir=tmp_path)
    tr.train(1)
    (tmp_path / "run.json").write_text('{"task": "toy", "demos": null, "replay_demos": null}')
    cfg, run = load_run(tmp_path)
    assert cfg == tr.cfg and run == {"task": "toy", "demos": None, "replay_demos": None}
    policy, state = load_policy(tmp_path, cfg, ToyVecEnv.obs_dim, ToyVecEnv.action_dim)
    assert state["iteration"] == 1
    obs = torch.randn(5, ToyVecEnv.obs_dim) * 3
    with torch.no_grad():
        assert torch.equal(actor(policy)(obs), tr.policy.mean(obs).clamp(-1, 1))
    with pytest.raises(DexteachError, match="checkpoint.pt: the policy weights do not fit"):
        load_policy(tmp_path, cfg, ToyVecEnv.obs_dim + 1, ToyVecEnv.action_dim)
    (tmp_path / "checkpoint.pt").unlink()
    with pytest.raises(DexteachError, match="no checkpoint in"):
        load_policy(tmp_path, cfg, ToyVecEnv.obs_dim, ToyVecEnv.action_dim)


def test_kept_policies_are_the_policy_of_their_iteration(cfg_factory, tmp_path):
    cfg = cfg_factory("ppo", num_envs=4)
    cfg.log.keep_every = 2
    tr = Trainer(cfg, ToyVecEnv(4), run_dir=tmp_path)
    seen = {}
    for total in (2, 4, 5):
        tr.train(total)
        seen[tr.iteration] = {k: v.clone() for k, v in tr.policy.state_dict().items()}
    assert sorted(p.name for p in (tmp_path / "policies").iterdir()) == ["iteration_2.pt", "iteration_4.pt"]
    (tmp_path / "run.json").write_text('{"task": "toy", "demos": null, "replay_demos": null}')
    run_cfg, _ = load_run(tmp_path)
    for it in (2, 4):
        policy, state = load_policy(tmp_path, run_cfg, ToyVecEnv.obs_dim, ToyVecEnv.action_dim, iteration=it)
        assert state["iteration"] == it
        assert all(torch.equal(policy.state_dict()[k], seen[it][k]) for k in seen[it])
        assert not all(torch.equal(policy.state_dict()[k], seen[5][k]) for k in seen[it])  # not the latest
    with pytest.raises(DexteachError, match=r"kept no policy at iteration 3; kept: 2, 4"):
        load_policy(tmp_path, run_cfg, ToyVecEnv.obs_dim, ToyVecEnv.action_dim, iteration=3)
    plain = tmp_path / "plain"
    Trainer(cfg_factory("ppo", num_envs=4), ToyVecEnv(4), run_dir=plain).train(2)
    assert not (plain / "policies").exists()  # keep_every = 0: none kept
    (plain / "run.json").write_text('{"task": "toy", "demos": null, "replay_demos": null}')
    with pytest.raises(DexteachError, match="it keeps none"):
        load_policy(plain, load_run(plain)[0], ToyVecEnv.obs_dim, ToyVecEnv.action_dim, iteration=2)


def test_add_demos_reads_through_the_given_loader(cfg_factory, tmp_path):
    """rl reads no demo file: add-demos goes through the loader the caller gives, and is refused without one."""
    cfg = cfg_factory("ibc-rl", num_envs=4)
    bare = Trainer(cfg, ToyVecEnv(4), demos=toy_demos(1))
    bare.send("add-demos", "more.npz")
    events = bare.iterate()["events"]
    assert any(e["event"] == "command_rejected" and "reads no demo files" in e["reason"] for e in events)
    asked = []

    def loader(spec: str):
        asked.append(spec)
        return toy_demos(2)

    tr = Trainer(cfg, ToyVecEnv(4), demos=toy_demos(1), load_demos=loader)
    tr.send("add-demos", "anything:0")
    tr.iterate()
    assert asked == ["anything:0"] and tr.demos.num_episodes == 3 and tr.added_demo_paths == ["anything:0"]
    save_npz(tmp_path / "d.npz", toy_demos(2))
    with pytest.raises(DexteachError, match="reads no demo files"):  # a resume that must reload added demos
        Trainer(cfg, ToyVecEnv(4)).load_state_dict({**tr.state_dict(), "added_demos": [str(tmp_path / "d.npz")]})


def test_a_config_from_before_switch_on_keeps_the_return_switch(cfg_factory, tmp_path):
    import json

    tr = Trainer(cfg_factory("ppo", num_envs=4), ToyVecEnv(4), run_dir=tmp_path)  # every config has the field
    tr.train(1)
    (tmp_path / "run.json").write_text('{"task": "toy", "demos": null, "replay_demos": null}')
    assert load_run(tmp_path)[0].curriculum.switch_on == "completion"  # written today: the default
    data = json.loads((tmp_path / "config.json").read_text())
    del data["curriculum"]["switch_on"]  # as a run started before the field existed wrote it
    (tmp_path / "config.json").write_text(json.dumps(data))
    assert load_run(tmp_path)[0].curriculum.switch_on == "return"  # it resumes under the rule it started with
