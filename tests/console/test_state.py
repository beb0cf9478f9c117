"""Readers of run dirs: incremental tail, R_u bookkeeping, status, discovery (numbers worked out by hand)."""

import json

from dexteach.console.state import MetricsTail, Run, demo_paths, discover_runs, run_status, schedule_state


def _row(it, r_bar=None, events=(), subtask=0):
    return {"iteration": it, "env_steps": 64 * it, "r_bar": r_bar, "mean_episode_return": r_bar,
            "normalised_return": 0.5, "success_rate": 0.0, "subtask": subtask, "losses": {"bc": 1.0},
            "events": list(events)}


def _ev(it, kind, reason="", **kw):
    return {"iteration": it, "event": kind, "reason": reason, **kw}


def test_tail_reads_only_new_bytes_and_waits_for_a_whole_line(tmp_path):
    path = tmp_path / "metrics.jsonl"
    path.write_text(json.dumps(_row(1)) + "\n" + '{"iteration": 2, "env_')
    tail = MetricsTail(tmp_path)
    assert tail.poll() == 1
    first_offset = tail.offset
    assert first_offset == len(json.dumps(_row(1))) + 1
    assert "losses" not in tail.rows[0]  # compact rows: curves and events only
    with path.open("a") as f:
        f.write('steps": 128}\n')
    assert tail.poll() == 1 and tail.rows[1] == {"iteration": 2, "env_steps": 128, "events": []}
    assert tail.poll() == 0
    path.write_text(json.dumps(_row(7)) + "\n")  # replaced by a shorter file: start over
    assert tail.poll() == 1 and tail.generation == 1 and [r["iteration"] for r in tail.rows] == [7]


def _ru(filled, best, since_best, window=4):
    return {"window": window, "filled": filled, "oldest": None, "best": best, "since_best": since_best}


def test_stuck_window_is_the_trainers_logged_state():
    """R_u comes from the trainer's own ``r_u`` in each metrics line (issue 23: no replay of eq 19 here)."""
    cfg = {"stuck": {"enabled": True, "window": 4}, "iterations": 100, "method": "ibc-rl"}
    rows = [
        {"iteration": 0, "events": [_ev(0, "thresholds", thresholds=[5.0]), _ev(0, "subtask_start", subtask=0)]},
        {**_row(1, None), "r_u": _ru(0, None, 0)},
        {**_row(2, 2.5), "r_u": _ru(4, 3.0, 2)},
    ]
    s = schedule_state(rows, cfg, ["reach", "manipulation"])
    assert s["stuck"] == {"enabled": True, "window": 4, "filled": 4, "best": 3.0, "since_best": 2, "logged": True}
    assert (s["subtask"], s["subtask_name"], s["threshold"], s["r_bar"]) == (0, "reach", 5.0, 2.5)
    rows.append({**_row(3, 6.0, [_ev(3, "subtask_switch", "r_bar 6 >= r_thre^0 5", subtask=1)], subtask=1),
                 "r_u": _ru(1, 6.0, 0)})
    s = schedule_state(rows, cfg, ["reach", "manipulation"])
    assert s["stuck"]["filled"] == 1 and s["stuck"]["best"] == 6.0
    assert s["subtask"] == 1 and s["threshold"] is None  # the last subtask has no threshold
    assert s["subtask_since"] == 3
    assert schedule_state(rows[:2] + [_row(9, 1.0)], cfg)["stuck"]["filled"] == 0  # a row without r_u: the last
    assert schedule_state([{**_row(1), "r_u": {"filled": "x", "best": "y"}}], cfg)["stuck"]["filled"] == 0


def test_commands_do_not_push_schedule_events_out_of_view():
    cfg = {"iterations": 100, "method": "ibc-rl"}
    rows = [_row(1, events=[_ev(1, "subtask_switch", subtask=1), _ev(1, "add_demos", "2 demo(s) added")]),
            _row(2, events=[_ev(2, "command", "teacher: replay") for _ in range(20)])]
    s = schedule_state(rows, cfg)
    assert [e["event"] for e in s["events"]] == ["add_demos", "subtask_switch"]  # today: 15 command rows
    assert len(s["commands"]) == 15 and {e["event"] for e in s["commands"]} == {"command"}


def test_status_paused_waiting_finished():
    cfg = {"iterations": 3}
    assert run_status([], cfg)["state"] == "starting"
    assert run_status([_row(1)], cfg)["state"] == "training"
    paused = [_row(1), {"iteration": 1, "events": [_ev(1, "paused", "waiting for teach-cmd resume")]}]
    assert run_status(paused, cfg)["state"] == "paused"
    waiting = [_row(1), {"iteration": 1, "events": [_ev(1, "subtask_switch", subtask=1),
                                                    _ev(1, "missing_demos", "no demos for subtask 1: waiting")]}]
    st = run_status(waiting, cfg)
    assert st["state"] == "waiting" and st["waiting_subtask"] == 1
    assert run_status([_row(1), _row(2), _row(3)], cfg)["state"] == "finished"


def test_discovers_runs_of_an_experiment_folder_without_following_symlinks(tmp_path):
    for task, method, seed in [("toy", "ppo", 0), ("toy", "ibc-rl", 0), ("toy", "ibc-rl", 1)]:
        d = tmp_path / task / method / f"seed{seed}"
        d.mkdir(parents=True)
        (d / "config.json").write_text(json.dumps({"task": task, "method": method, "seed": seed}))
    outside = tmp_path.parent / f"{tmp_path.name}_outside"
    (outside / "run").mkdir(parents=True)
    (outside / "run" / "config.json").write_text("{}")
    (tmp_path / "link").symlink_to(outside, target_is_directory=True)
    found = [p.relative_to(tmp_path).as_posix() for p in discover_runs(tmp_path)]
    assert found == ["toy/ibc-rl/seed0", "toy/ibc-rl/seed1", "toy/ppo/seed0"]
    assert discover_runs(tmp_path / "toy" / "ppo" / "seed0") == [(tmp_path / "toy" / "ppo" / "seed0").resolve()]


def test_demo_paths_include_files_the_teacher_added(tmp_path):
    (tmp_path / "run.json").write_text(json.dumps({"task": "toy", "demos": "/d/a.npz", "replay_demos": None}))
    (tmp_path / "metrics.jsonl").write_text(json.dumps(_row(1, events=[_ev(1, "command", "teacher: add-demos /d/b.h5"),
                                                                      _ev(1, "command", "teacher: replay")])) + "\n")
    run = Run(tmp_path, tmp_path)
    run.tail.poll()
    assert demo_paths(run) == ["/d/a.npz", "/d/b.h5"]


def test_matches_the_trainers_own_stuck_window(tmp_path):
    from dexteach.rl import toy_demos
    from dexteach.rl.config import PRESETS
    from dexteach.rl.schedule import StuckReplay
    from dexteach.rl.toy import ToyVecEnv
    from dexteach.rl.trainer import Trainer

    cfg = PRESETS["small"]()
    cfg.task, cfg.method, cfg.num_envs, cfg.iterations = "toy", "ibc-rl", 8, 25
    cfg.episode_window, cfg.stuck.window, cfg.torch_threads = 4, 3, 1
    cfg.log.progress = cfg.log.tensorboard = False
    cfg.curriculum.thresholds = (1e9,)  # stay in subtask 0 so the stuck detector has time to fire
    trainer = Trainer(cfg, ToyVecEnv(8, seed=0), demos=toy_demos(3, max_episode_steps=50), run_dir=tmp_path)
    trainer.train()
    run = Run(tmp_path, tmp_path)
    run.tail.poll()
    s = schedule_state(run.tail.rows, json.loads((tmp_path / "config.json").read_text()))
    plugin = next(p for p in trainer.plugins if isinstance(p, StuckReplay))
    assert s["stuck"]["filled"] == len(plugin.history)
    assert s["stuck"]["best"] == (max(plugin.history) if plugin.history else None)
    assert s["iteration"] == 25 and s["threshold"] == 1e9
    kinds = [e["event"] for r in run.tail.rows for e in r["events"]]
    assert "stuck" in kinds  # the window was cleared at least once on the way


def test_a_completion_threshold_is_shown_against_the_completion_share_not_r_bar():
    cfg = {"stuck": {"enabled": True, "window": 4}, "iterations": 100, "method": "ibc-rl"}
    ev = _ev(0, "thresholds", thresholds=[0.7], measures=["subtask_done_rate"])
    rows = [{"iteration": 0, "events": [ev, _ev(0, "subtask_start", subtask=0)]},
            {**_row(1, None), "subtask_done_rate": 0.9},  # R_e not full yet: nothing to compare
            {**_row(2, 250.0), "subtask_done_rate": 0.25}]
    s = schedule_state(rows[:2], cfg, ["reach", "manipulation"])
    assert (s["measure"], s["threshold"], s["value"]) == ("subtask_done_rate", 0.7, None)
    s = schedule_state(rows, cfg, ["reach", "manipulation"])
    assert (s["measure"], s["threshold"], s["value"], s["r_bar"]) == ("subtask_done_rate", 0.7, 0.25, 250.0)
    old = [{"iteration": 0, "events": [_ev(0, "thresholds", thresholds=[5.0])]}, _row(1, 2.5)]  # an older run
    s = schedule_state(old, cfg, ["reach", "manipulation"])
    assert (s["measure"], s["value"]) == ("r_bar", 2.5)
