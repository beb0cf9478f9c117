"""The ablation knobs of Figs. 9-12 in the learner (toy env) and in specs (arms, demo subsets, noisy demos)."""

import torch

from dexteach.experiments.spec import demo_file, load_spec
from dexteach.rl import ToyVecEnv, Trainer, save_npz, small, toy_demos
from dexteach.rl.schedule import AblationCurriculum, ScopedReplay, StuckReplay, SubtaskCurriculum


def tiny(method, **over):
    cfg = small()
    cfg.method, cfg.num_envs, cfg.torch_threads = method, 8, 1
    cfg.policy.actor_hidden = cfg.policy.critic_hidden = (16,)
    cfg.episode_window, cfg.stuck.window = 8, 4
    cfg.log.progress = cfg.log.tensorboard = False
    cfg.curriculum.thresholds = (1e9,)  # eq 14 never switches on its own
    cfg.bc.epochs = cfg.bc.replay_epochs = 1
    for key, value in over.items():
        section, name = key.split("__")
        setattr(getattr(cfg, section), name, value)
    return cfg


def events(trainer, n):
    out = []
    for _ in range(n):
        out += trainer.iterate()["events"]
    return out


def test_defaults_keep_the_thesis_plugins():
    tr = Trainer(tiny("ibc-rl"), ToyVecEnv(8), demos=toy_demos(3))
    assert [type(p) for p in tr.plugins] == [SubtaskCurriculum, StuckReplay]


def test_switch_after_moves_on_after_k_iterations_and_survives_resume(tmp_path):
    demos = toy_demos(3)
    tr = Trainer(tiny("ibc-rl", curriculum__switch_after=3), ToyVecEnv(8), demos=demos, run_dir=tmp_path)
    assert isinstance(tr.plugins[0], AblationCurriculum)
    evs = events(tr, 2)
    assert tr.subtask == 0 and not [e for e in evs if e["event"] == "subtask_switch"]
    tr.save()
    again = Trainer(tiny("ibc-rl", curriculum__switch_after=3), ToyVecEnv(8), demos=demos, run_dir=tmp_path)
    again.load(tmp_path / "checkpoint.pt")
    switch = [e for e in events(again, 2) if e["event"] == "subtask_switch"]
    assert [(e["iteration"], e["subtask"]) for e in switch] == [(3, 1)]  # 3 iterations after subtask 0 began


def test_bc_scope_whole_clones_every_demo_pair_at_subtask_start():
    demos = toy_demos(3)
    n_all, n_reach = len(demos.arrays(None)[0]), len(demos.arrays(0)[0])
    assert n_reach < n_all
    thesis = Trainer(tiny("ibc-rl"), ToyVecEnv(8), demos=demos)
    whole = Trainer(tiny("ibc-rl", curriculum__bc_scope="whole"), ToyVecEnv(8), demos=demos)
    bc_thesis = [e for e in events(thesis, 1) if e["event"] == "bc"]
    bc_whole = [e for e in events(whole, 1) if e["event"] == "bc"]
    assert [e["pairs"] for e in bc_thesis] == [n_reach]
    assert [e["pairs"] for e in bc_whole] == [n_all]


def test_replay_at_fixed_iterations_subtask_and_whole_scope():
    demos, perfect = toy_demos(3), toy_demos(2, noise=0.0, seed=7)
    n_perfect_all, n_perfect_reach = len(perfect.arrays(None)[0]), len(perfect.arrays(0)[0])
    sub = Trainer(tiny("ibc-rl", stuck__replay_at=(2, 4), stuck__enabled=False), ToyVecEnv(8), demos=demos,
                  replay_demos=perfect)
    assert isinstance(sub.plugins[-1], ScopedReplay)
    evs = events(sub, 5)
    assert [e["iteration"] for e in evs if e["event"] == "replay"] == [2, 4]
    assert [e["pairs"] for e in evs if e["event"] == "bc" and "replay" in e["reason"]] == [n_perfect_reach] * 2
    whole = Trainer(tiny("ibc-rl", stuck__replay_at=(3,), stuck__replay_scope="whole", stuck__enabled=False),
                    ToyVecEnv(8), demos=demos, replay_demos=perfect)
    evs = events(whole, 3)
    assert [e["pairs"] for e in evs if e["event"] == "bc" and "replay" in e["reason"]] == [n_perfect_all]


def test_warm_start_with_fixed_replays_changes_the_actor_at_that_iteration():
    demos = toy_demos(3)
    tr = Trainer(tiny("warm-start", stuck__replay_at=(2,)), ToyVecEnv(8), demos=demos)
    evs = events(tr, 1)
    assert [e["event"] for e in evs if e["event"] in ("bc", "replay")] == ["bc"]  # the warm start
    before = [p.detach().clone() for p in tr.policy.actor.parameters()]
    evs = events(tr, 1)
    assert [e["event"] for e in evs if e["event"] in ("bc", "replay")] == ["replay", "bc"]
    assert any(not torch.equal(a, b) for a, b in zip(before, tr.policy.actor.parameters(), strict=True))


def test_demo_subset_selector_checks_the_file_part(tmp_path):
    assert demo_file("d/demos.hdf5:0,2,5") == demo_file("d/demos.hdf5:3").parent / "demos.hdf5"
    assert str(demo_file("C.hdf5")) == "C.hdf5"
    save_npz(tmp_path / "toy.npz", toy_demos(3))
    spec = tmp_path / "s.toml"
    spec.write_text(f'tasks = ["toy"]\nseeds = 2\niterations = 3\nnum_envs = 4\n'
                    f'[arms.six]\nlabel = "six demos"\ndemos = "{tmp_path}/toy.npz"\n'
                    f'[arms.one]\nlabel = "one demo"\ndemos = "{tmp_path}/toy.npz:0"\n'
                    '[arms.one.cfg]\ncurriculum.switch_after = 2\nstuck.replay_at = [2]\n')
    s = load_spec(spec)
    assert [(t.group, t.seed, t.demos) for t in s.trials] == [
        ("six", 0, f"{tmp_path}/toy.npz"), ("six", 1, f"{tmp_path}/toy.npz"),
        ("one", 0, f"{tmp_path}/toy.npz:0"), ("one", 1, f"{tmp_path}/toy.npz:0")]
    assert s.trials[2].cfg == {"curriculum.switch_after": 2, "stuck.replay_at": [2]}
    assert s.groups == {"six": "six demos", "one": "one demo"}
