import json
import threading
import time

import pytest
import torch

from dexteach.demos.source import load_teacher_file
from dexteach.rl import ToyVecEnv, Trainer, save_npz, send_command, toy_demos


def _params(tr):
    return [p.detach().clone() for p in tr.policy.parameters()]


def test_toy_env_solved_by_ppo(cfg_factory):
    cfg = cfg_factory("ppo", num_envs=64)
    cfg.policy.actor_hidden = cfg.policy.critic_hidden = (64, 64)
    cfg.ppo.num_steps, cfg.episode_window = 16, 64
    tr = Trainer(cfg, ToyVecEnv(64, seed=0))
    first = tr.iterate()
    for _ in range(39):
        last = tr.iterate()
    # a random policy scores ~0.05 normalised; reaching the object reliably gives > 0.25
    assert first["normalised_return"] is None or first["normalised_return"] < 0.15
    assert last["normalised_return"] > 0.25


def test_exact_resume_after_kill(cfg_factory, tmp_path):
    k = 3
    demos = toy_demos(4, max_episode_steps=20)

    def make(run_dir):
        cfg = cfg_factory("ibc-rl", num_envs=8)
        cfg.log.save_interval = k
        cfg.curriculum.thresholds = (5.0,)
        return Trainer(cfg, ToyVecEnv(8, seed=1, max_episode_steps=20), demos=demos, run_dir=run_dir)

    straight = make(tmp_path / "a")
    straight.train(2 * k)
    killed = make(tmp_path / "b")
    killed.train(k)
    killed.iterate()  # progress after the last checkpoint, lost in the "kill"
    resumed = make(tmp_path / "b")
    resumed.load(tmp_path / "b" / "checkpoint.pt")
    assert resumed.iteration == k
    resumed.train(2 * k)
    assert all(torch.equal(a, b) for a, b in zip(_params(straight), _params(resumed), strict=False))
    assert straight.ppo.learning_rate == resumed.ppo.learning_rate
    assert list(straight.ep_returns) == list(resumed.ep_returns)
    assert straight.subtask == resumed.subtask
    a = [json.loads(x) for x in (tmp_path / "a" / "metrics.jsonl").read_text().splitlines()]
    assert [m["iteration"] for m in a if "losses" in m] == list(range(1, 2 * k + 1))


def test_checkpoint_round_trip(cfg_factory, tmp_path):
    cfg = cfg_factory("ppo", num_envs=8)
    tr = Trainer(cfg, ToyVecEnv(8), run_dir=tmp_path)
    tr.train(2)
    path = tr.save()
    other = Trainer(cfg, ToyVecEnv(8), run_dir=tmp_path)
    other.load(path)
    assert all(torch.equal(a, b) for a, b in zip(_params(tr), _params(other), strict=False))
    assert other.iteration == 2 and other.env_steps == tr.env_steps
    assert other.ppo.optimizer.state_dict()["state"].keys() == tr.ppo.optimizer.state_dict()["state"].keys()
    assert not list(tmp_path.glob(".*tmp*"))


def test_metrics_and_run_dir_contents(cfg_factory, tmp_path):
    cfg = cfg_factory("ibc-rl", num_envs=8)
    cfg.log.tensorboard = True
    tr = Trainer(cfg, ToyVecEnv(8, max_episode_steps=8), demos=toy_demos(3), run_dir=tmp_path)
    tr.train(3)
    lines = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    m = lines[-1]
    for key in (
        "iteration",
        "env_steps",
        "mean_episode_return",
        "normalised_return",
        "success_rate",
        "subtask",
        "losses",
        "events",
    ):
        assert key in m
    assert 0.0 <= m["normalised_return"] <= 1.0
    first_events = [e["event"] for e in lines[0]["events"]]
    assert first_events[:3] == ["thresholds", "subtask_start", "bc"]
    assert json.loads((tmp_path / "config.json").read_text())["ppo"]["gamma"] == 0.96
    assert (tmp_path / "git.txt").read_text().strip()
    assert list((tmp_path / "tb").iterdir())


def test_missing_demos_waits_for_continue(cfg_factory, tmp_path):
    cfg = cfg_factory("ibc-rl", num_envs=4)
    tr = Trainer(cfg, ToyVecEnv(4), run_dir=tmp_path)
    _send_when_live(tmp_path, "continue")  # a command sent before the trainer started would be dropped as stale
    tr.train(1)
    kinds = [(e["event"], e["reason"]) for e in _all_events(tmp_path)]
    assert kinds[2][0] == "missing_demos" and "waiting" in kinds[2][1]
    assert ("command", "teacher: continue") in kinds
    assert any(k == "missing_demos" and "without BC" in r for k, r in kinds)


def test_missing_demos_add_demos_file_unblocks(cfg_factory, tmp_path):
    save_npz(tmp_path / "d.npz", toy_demos(3))
    run = tmp_path / "run"
    tr = Trainer(cfg_factory("ibc-rl", num_envs=4), ToyVecEnv(4), run_dir=run, load_demos=load_teacher_file)
    _send_when_live(run, "add-demos", str(tmp_path / "d.npz"))
    tr.train(1)
    kinds = [e["event"] for e in _all_events(run)]
    assert kinds.index("add_demos") < kinds.index("bc")
    assert tr.demos is not None and tr.added_demo_paths


def test_on_missing_demos_continue_does_not_wait(cfg_factory):
    cfg = cfg_factory("warm-start", num_envs=4)
    cfg.curriculum.on_missing_demos = "continue"
    tr = Trainer(cfg, ToyVecEnv(4))
    m = tr.iterate()
    assert [e["event"] for e in m["events"]] == ["missing_demos"]


def test_in_process_commands(cfg_factory):
    tr = Trainer(cfg_factory("ibc-rl", num_envs=4), ToyVecEnv(4), demos=toy_demos(3))
    tr.iterate()
    tr.send("replay")
    tr.send("next-subtask")
    tr.send("pause")
    threading.Timer(0.2, tr.send, args=("resume",)).start()
    m = tr.iterate()
    kinds = [e["event"] for e in m["events"]]
    assert kinds[:3] == ["command", "replay", "bc"] and "subtask_switch" in kinds and "paused" in kinds
    assert tr.subtask == 1 and not tr.paused


def _all_events(run_dir):
    out = []
    for line in (run_dir / "metrics.jsonl").read_text().splitlines():
        out += json.loads(line).get("events", [])
    return out


def _send_when_live(run_dir, cmd, arg=None):
    """Send `cmd` from a thread as soon as the trainer marks the run live (as a teacher's terminal would)."""

    def send():
        for _ in range(2000):
            if (run_dir / "trainer.json").is_file():
                send_command(run_dir, cmd, arg)
                return
            time.sleep(0.005)

    threading.Thread(target=send, daemon=True).start()


def test_added_demos_relog_the_thresholds(cfg_factory, tmp_path):
    """r_thre^i depends on the demos (eq 14): after add-demos the new values are logged, so a reader stays right."""
    save_npz(tmp_path / "more.npz", toy_demos(3, max_episode_steps=50))
    tr = Trainer(cfg_factory("ibc-rl", num_envs=4), ToyVecEnv(4), demos=toy_demos(1, max_episode_steps=50),
                 load_demos=load_teacher_file)
    first = [e for e in tr.iterate()["events"] if e["event"] == "thresholds"]
    tr.send("add-demos", str(tmp_path / "more.npz"))
    events = tr.iterate()["events"]
    again = [e for e in events if e["event"] == "thresholds"]
    assert len(first) == 1 and len(again) == 1 and "added demos" in again[0]["reason"]
    expected = tr.plugins[0].thresholds(tr)
    assert again[0]["thresholds"] == expected and tr.demos.num_episodes == 4
    assert [e["event"] for e in tr.iterate()["events"]].count("thresholds") == 0  # once per change


def _actor(tr):
    return {k: v.clone() for k, v in tr.policy.state_dict().items() if not k.startswith("critic")}


def test_critic_warmup_after_bc_trains_only_the_critic_for_its_iterations(cfg_factory, tmp_path):
    cfg = cfg_factory("warm-start", num_envs=4)
    cfg.bc.critic_warmup, cfg.log.save_interval = 3, 1
    tr = Trainer(cfg, ToyVecEnv(4, max_episode_steps=8), demos=toy_demos(3), run_dir=tmp_path)
    tr._start()  # the warm start's BC
    cloned = _actor(tr)
    rows = [tr.iterate() for _ in range(2)]
    assert all(r["losses"].get("critic_only") == 1.0 for r in rows)
    assert all(torch.equal(_actor(tr)[k], v) for k, v in cloned.items())
    bc = [e for e in rows[0]["events"] if e["event"] == "bc"]
    assert bc and bc[0]["critic_warmup"] == 3
    # a resume in the middle of the warm-up finishes it: one more critic-only iteration, then PPO moves the actor
    tr2 = Trainer(cfg, ToyVecEnv(4, max_episode_steps=8), demos=toy_demos(3), run_dir=tmp_path)
    tr2.load(tmp_path / "checkpoint.pt")
    assert tr2.critic_warmup_left == 1
    assert tr2.iterate()["losses"].get("critic_only") == 1.0
    assert all(torch.equal(_actor(tr2)[k], v) for k, v in cloned.items())
    assert "critic_only" not in tr2.iterate()["losses"]
    assert any(not torch.equal(_actor(tr2)[k], v) for k, v in cloned.items())


def test_no_critic_warmup_by_default(cfg_factory):
    tr = Trainer(cfg_factory("warm-start", num_envs=4), ToyVecEnv(4, max_episode_steps=8), demos=toy_demos(3))
    tr._start()
    cloned = _actor(tr)
    assert "critic_only" not in tr.iterate()["losses"]
    assert any(not torch.equal(_actor(tr)[k], v) for k, v in cloned.items())


def test_demo_term_decays_from_each_bc_phase_and_survives_a_resume(cfg_factory, tmp_path):
    cfg = cfg_factory("warm-start", num_envs=4)
    cfg.bc.aux_weight, cfg.bc.aux_decay, cfg.log.save_interval = 0.5, 0.8, 2
    tr = Trainer(cfg, ToyVecEnv(4, max_episode_steps=8), demos=toy_demos(3), run_dir=tmp_path)
    rows = [tr.iterate() for _ in range(3)]
    assert [r["losses"]["bc_aux_weight"] for r in rows] == pytest.approx([0.5, 0.4, 0.32])
    assert all(r["losses"]["bc_aux"] > 0 for r in rows)
    tr2 = Trainer(cfg, ToyVecEnv(4, max_episode_steps=8), demos=toy_demos(3), run_dir=tmp_path)
    tr2.load(tmp_path / "checkpoint.pt")  # written after iteration 2
    assert tr2.aux_age == 2 and tr2.aux_scope == (None, False)
    assert all(torch.equal(a, b) for a, b in zip(tr2._aux_data, tr._aux_data, strict=True))
    assert tr2.iterate()["losses"]["bc_aux_weight"] == pytest.approx(0.32)


def test_no_demo_term_by_default(cfg_factory):
    tr = Trainer(cfg_factory("warm-start", num_envs=4), ToyVecEnv(4, max_episode_steps=8), demos=toy_demos(3))
    assert "bc_aux" not in tr.iterate()["losses"] and tr._aux_data is None


def test_linear_schedule_anneals_the_learning_rate_over_the_budget(cfg_factory):
    cfg = cfg_factory("ppo", num_envs=4)
    cfg.iterations, cfg.ppo.schedule, cfg.ppo.learning_rate, cfg.ppo.lr_min = 4, "linear", 1e-3, 3e-4
    tr = Trainer(cfg, ToyVecEnv(4))
    lrs = [tr.iterate()["losses"]["learning_rate"] for _ in range(4)]
    # 1e-3 x (1 - k/4) for k = 0..3, floored at lr_min: 1e-3, 7.5e-4, 5e-4, 3e-4 (2.5e-4 < lr_min)
    assert lrs == pytest.approx([1e-3, 7.5e-4, 5e-4, 3e-4])
    assert tr.ppo.optimizer.param_groups[0]["lr"] == pytest.approx(3e-4)
    cfg.ppo.schedule = "fixed"
    fixed = Trainer(cfg, ToyVecEnv(4))
    assert [fixed.iterate()["losses"]["learning_rate"] for _ in range(2)] == pytest.approx([1e-3, 1e-3])


class _SucceedAtStep3Env(ToyVecEnv):
    """Success holds at step 3 of every episode of envs 0 and 1, and at the last step (10) of env 2's only."""

    def step(self, actions):
        t_next = self.t + 1
        obs, rew, term, trunc, info = super().step(actions)
        env = torch.arange(self.num_envs)
        info["success"] = ((t_next == 3) & (env < 2)) | ((t_next == 10) & (env == 2))
        return obs, rew, term, trunc, info


def test_training_counts_success_at_the_end_and_at_any_step(cfg_factory, tmp_path):
    cfg = cfg_factory("ppo", num_envs=4)
    cfg.ppo.num_steps = 20  # two 10-step episodes per env and iteration
    cfg.log.save_interval = 1
    tr = Trainer(cfg, _SucceedAtStep3Env(4, max_episode_steps=10, grab_radius=0.0), run_dir=tmp_path / "r")
    tr.train(1)
    m = [json.loads(x) for x in (tmp_path / "r" / "metrics.jsonl").read_text().splitlines() if "losses" in x][-1]
    # 8 episodes: env 2's two end in success; envs 0 and 1's four succeeded at step 3 only (Bi-DexHands' latch)
    assert m["episodes"] == 8
    assert m["success_rate"] == pytest.approx(2 / 8) and m["success_any_rate"] == pytest.approx(6 / 8)
    assert sum(tr.state_dict()["episodes"][4]) == 6.0


def test_success_at_any_step_survives_a_checkpoint_mid_episode(cfg_factory, tmp_path):
    def make(run_dir):
        cfg = cfg_factory("ppo", num_envs=4)
        cfg.ppo.num_steps = 5  # a checkpoint after step 5: envs 0 and 1 have latched their step-3 success
        cfg.log.save_interval = 1
        return Trainer(cfg, _SucceedAtStep3Env(4, max_episode_steps=10, grab_radius=0.0), run_dir=run_dir)

    first = make(tmp_path / "r")
    first.train(1)
    assert first.state_dict()["ep_acc"][3].tolist() == [True, True, False, False]
    resumed = make(tmp_path / "r")
    resumed.load(tmp_path / "r" / "checkpoint.pt")
    m = resumed.iterate()  # steps 6-10: the first episodes end, the latch came from the checkpoint
    assert m["episodes"] == 4 and m["success_any_rate"] == pytest.approx(3 / 4)
    assert m["success_rate"] == pytest.approx(1 / 4)


def test_initial_weights_do_not_depend_on_the_thread_count(cfg_factory):
    # the orthogonal init's QR rounds differently on 1 and 2 threads (measured: 1.8e-6 apart); the trainer builds
    # the policy on one thread, so a seed gives the same weights whatever the caller's (or the machine's) count
    old = torch.get_num_threads()
    weights = []
    try:
        for n in (2, 1):
            torch.set_num_threads(n)
            cfg = cfg_factory("ppo", num_envs=4)
            cfg.policy.actor_hidden = cfg.policy.critic_hidden = (256, 128)
            weights.append(_params(Trainer(cfg, ToyVecEnv(4, seed=0))))
    finally:
        torch.set_num_threads(old)
    assert all(torch.equal(a, b) for a, b in zip(*weights, strict=True))
