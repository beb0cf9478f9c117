import math

import numpy as np
import pytest
import torch

from dexteach.errors import DexteachError
from dexteach.rl import (
    ArrayDemos,
    StuckReplay,
    SubtaskCurriculum,
    ToyVecEnv,
    Trainer,
    human_completion,
    human_return,
    is_stuck,
)
from dexteach.rl.config import StuckConfig


@pytest.mark.parametrize(
    "history, stuck",
    [
        ([1.0, 2.0, 3.0], False),  # increasing
        ([3.0, 2.0, 1.0], True),  # falling: oldest is the max
        ([2.0, 2.0, 2.0], True),  # flat: no increase in M
        ([1.0, 0.0, 0.5], True),
        ([2.0, 1.0, 2.5], False),  # recovered above the oldest
        ([3.0, 2.0], False),  # R_u not full yet
    ],
)
def test_is_stuck_on_constructed_histories(history, stuck):
    assert is_stuck(history, 3) is stuck


class FakeTrainer:
    def __init__(self):
        self.replays, self.events = [], []

    def replay(self, reason):
        self.replays.append(reason)

    def log_event(self, kind, reason, **data):
        self.events.append(kind)


def test_stuck_replay_fires_then_needs_m_fresh_iterations():
    plugin, t = StuckReplay(StuckConfig(window=4)), FakeTrainer()
    fired = []
    for i, r in enumerate([None, None, 5.0, 4.0, 4.0, 3.0, 2.0, 2.0, 2.0, 1.0, 6.0]):
        n = len(t.replays)
        plugin.after_iteration(t, {"r_bar": r})
        if len(t.replays) > n:
            fired.append(i)
    # None entries (R_e not full) are skipped; fires at the 4th value, R_u cleared, again 4 values later
    assert fired == [5, 9]
    assert t.events == ["stuck", "stuck"]
    plugin.after_iteration(t, {"r_bar": 1.0})
    plugin.on_subtask(t, 1)
    assert plugin.history == type(plugin.history)() and plugin.state_dict() == {"history": []}


def _hand_demos():
    # demo 0: subtask 0 rewards [1, 1], subtask 1 [2, 2]; demo 1: subtask 0 [3], subtask 1 [2, 2, 2]
    sub = np.array([0, 0, 1, 1, 0, 1, 1, 1])
    ep = np.array([0, 0, 0, 0, 1, 1, 1, 1])
    rew = np.array([1, 1, 2, 2, 3, 2, 2, 2], dtype=float)
    obs = np.zeros((8, ToyVecEnv.obs_dim), np.float32)
    return ArrayDemos(obs, np.zeros((8, 2), np.float32), sub, ep, rew, task="toy", subtasks=ToyVecEnv.subtasks)


def test_human_return_by_hand():
    d = _hand_demos()
    assert human_return(d, 0, 10) == pytest.approx(10 * (1.0 + 3.0) / 2)
    assert human_return(d, 1, 10) == pytest.approx(10 * (6 / 4 + 9 / 4) / 2)


def _trainer(cfg_factory, **curriculum):
    cfg = cfg_factory("ibc-rl", num_envs=4)
    for k, v in curriculum.items():
        setattr(cfg.curriculum, k, v)
    env = ToyVecEnv(4, max_episode_steps=10)
    return Trainer(cfg, env, demos=_hand_demos())


@pytest.mark.parametrize("ceiling, subtask, replayed", [
    ("demos", 1, [17.0]),  # r_h^1 = 18.75: the detection at r_bar 19 is skipped, the one at 17 replays
    ("demos", 0, [19.0, 17.0]),  # r_h^0 = 20: both below it
    ("none", 1, [19.0, 17.0]),  # eq 18-19 as printed
])
def test_the_demos_ceiling_skips_replays_at_or_above_the_demos(cfg_factory, ceiling, subtask, replayed):
    tr = _trainer(cfg_factory)
    tr.subtask = subtask
    plugin, got = StuckReplay(StuckConfig(window=3, ceiling=ceiling)), []
    tr.replay = lambda reason: got.append(r)
    assert plugin.ceiling(tr) == (None if ceiling == "none" else pytest.approx([20.0, 18.75][subtask]))
    for r in [20.0, 19.0, 19.0, 18.0, 17.0, 17.0]:  # stuck at the 3rd value (r_bar 19) and the 6th (17)
        plugin.after_iteration(tr, {"r_bar": r})
    assert got == replayed
    stuck = [e for e in tr.events if e["event"] == "stuck"]
    assert len(stuck) == 2 and [e.get("replay", True) for e in stuck] == [r in replayed for r in (19.0, 17.0)]
    if len(replayed) == 1:
        assert "r_bar 19 is at or above the demos' 18.75: no replay (stuck.ceiling=demos)" in stuck[0]["reason"]


def test_threshold_from_demos_is_weight_times_human_return(cfg_factory):
    tr = _trainer(cfg_factory, weight=(0.5,), switch_on="return")
    cur = tr.plugins[0]
    assert isinstance(cur, SubtaskCurriculum)
    assert cur.thresholds(tr) == [pytest.approx(0.5 * 20.0)]


def test_threshold_with_negative_rewards_interpolates_from_lowest_return(cfg_factory):
    tr = _trainer(cfg_factory, weight=(0.5,), human_returns=(-2.0,))
    tr.env.reward_range = (-1.0, 0.0)  # lowest episode return L = -10
    assert tr.plugins[0].thresholds(tr) == [pytest.approx(-10 + 0.5 * (-2.0 + 10))]


def test_positive_human_return_uses_eq14_as_printed_even_with_negative_rewards(cfg_factory):
    # L = -1 * 10 = -10; r_h = 20 from the demos: printed eq 14 gives 0.5 * 20 = 10, the generalised form
    # would give -10 + 0.5 * (20 + 10) = 5
    tr = _trainer(cfg_factory, weight=(0.5,), switch_on="return")
    tr.env.reward_range = (-1.0, 1.0)
    assert tr.plugins[0].thresholds(tr) == [pytest.approx(10.0)]
    tr.plugins[0].on_start(tr)
    ev = next(e for e in tr.events if e["event"] == "thresholds")
    assert ev["thresholds"] == [pytest.approx(10.0)] and ev["printed"] == [pytest.approx(10.0)]
    assert ev["human_returns"] == [pytest.approx(20.0)] and ev["formula"] == ["w_p*r_h"]


def test_offset_form_restores_the_old_thresholds(cfg_factory):
    tr = _trainer(cfg_factory, weight=(0.5,), threshold_form="offset", switch_on="return")
    tr.env.reward_range = (-1.0, 1.0)  # L = -10, r_h = 20: -10 + 0.5 * 30 = 5
    assert tr.plugins[0].thresholds(tr) == [pytest.approx(5.0)]
    assert tr.plugins[0].threshold_parts(tr)[0]["printed"] == pytest.approx(10.0)


def test_threshold_event_logs_printed_and_used_when_they_differ(cfg_factory):
    # r_h = -2 <= 0: printed 0.7 * -2 = -1.4 would be above r_h; used -10 + 0.7 * 8 = -4.4
    tr = _trainer(cfg_factory, weight=(0.7,), human_returns=(-2.0,))
    tr.env.reward_range = (-1.0, 0.0)
    tr.plugins[0].on_start(tr)
    ev = next(e for e in tr.events if e["event"] == "thresholds")
    assert ev["printed"] == [pytest.approx(-1.4)] and ev["thresholds"] == [pytest.approx(-4.4)]
    assert ev["formula"] == ["L+w_p*(r_h-L)"]


def test_subtask_switch_on_constructed_history(cfg_factory):
    tr = _trainer(cfg_factory, thresholds=(7.0,))
    cur = tr.plugins[0]
    cur.on_start(tr)
    assert tr.subtask == 0
    kinds = [e["event"] for e in tr.events]
    assert kinds[:3] == ["thresholds", "subtask_start", "bc"]
    for r in [None, 1.0, 3.0, 6.9]:
        cur.after_iteration(tr, {"r_bar": r})
        assert tr.subtask == 0
    cur.after_iteration(tr, {"r_bar": 7.0})
    assert tr.subtask == 1
    switch = [e for e in tr.events if e["event"] == "subtask_switch"][0]
    assert "7 >= r_thre^0 7" in switch["reason"] and switch["name"] == "push"
    assert tr.events[-1]["event"] == "bc" and tr.events[-1]["subtask"] == 1
    cur.after_iteration(tr, {"r_bar": 1e9})  # the last subtask runs to the budget
    assert tr.subtask == 1


def test_no_demos_and_no_override_never_switches(cfg_factory):
    cfg = cfg_factory("ibc-rl", num_envs=4)
    tr = Trainer(cfg, ToyVecEnv(4))
    assert tr.plugins[0].thresholds(tr) == [math.inf]


def test_human_completion_counts_the_demos_whose_labels_move_past_the_subtask():
    # demos 0 and 1 reach subtask 1; demo 2 stays in subtask 0 to its end: 2 of 3 complete subtask 0
    sub = np.array([0, 1, 0, 0, 1, 0, 0, 0])
    ep = np.array([0, 0, 1, 1, 1, 2, 2, 2])
    d = ArrayDemos(np.zeros((8, ToyVecEnv.obs_dim), np.float32), np.zeros((8, 2), np.float32), sub, ep,
                   np.ones(8), task="toy", subtasks=ToyVecEnv.subtasks)
    assert human_completion(d, 0) == pytest.approx(2 / 3)
    with pytest.raises(DexteachError, match="last one"):
        human_completion(d, 1)
    # a file without subtask names (npz): the env's count decides; no demo leaves the reach: share 0
    bare = ArrayDemos(np.zeros((3, ToyVecEnv.obs_dim), np.float32), np.zeros((3, 2), np.float32), np.zeros(3),
                      np.zeros(3), task="toy")
    assert bare.subtasks == () and human_completion(bare, 0, 2) == 0.0


def test_completion_switch_compares_the_subtask_done_rate_not_the_return(cfg_factory):
    tr = _trainer(cfg_factory, weight=(0.7,))  # switch_on="completion", the default; both hand demos complete
    cur = tr.plugins[0]
    part = cur.threshold_parts(tr)[0]
    assert part["measure"] == "subtask_done_rate" and part["r_h"] == pytest.approx(1.0)
    assert cur.thresholds(tr) == [pytest.approx(0.7)]
    cur.on_start(tr)
    ev = next(e for e in tr.events if e["event"] == "thresholds")
    assert ev["measures"] == ["subtask_done_rate"] and ev["formula"] == ["w_p*completion"]
    # a return far above eq 14's w_p r_h = 14 does not switch; nor a full rate before R_e is full (r_bar None)
    for m in [{"r_bar": 1e6, "subtask_done_rate": 0.69}, {"r_bar": None, "subtask_done_rate": 1.0}]:
        cur.after_iteration(tr, m)
        assert tr.subtask == 0
    cur.after_iteration(tr, {"r_bar": -5.0, "subtask_done_rate": 0.7})
    assert tr.subtask == 1
    switch = next(e for e in tr.events if e["event"] == "subtask_switch")
    assert switch["reason"] == "subtask_done_rate 0.7 >= r_thre^0 0.7"


def test_return_overrides_select_the_return_measure(cfg_factory):
    tr = _trainer(cfg_factory, weight=(0.5,), human_returns=(30.0,))
    assert tr.plugins[0].threshold_parts(tr)[0]["measure"] == "r_bar"
    assert tr.plugins[0].thresholds(tr) == [pytest.approx(15.0)]


class _ReachOnceEnv(ToyVecEnv):
    """The first subtask's predicate holds at step 3 of every episode of env 0 only, never at an episode's end."""

    def step(self, actions):
        at3 = self.t == 2  # the step that makes t = 3
        obs, rew, term, trunc, info = super().step(actions)
        info["subtask_done"] = at3 & (torch.arange(self.num_envs) == 0)
        return obs, rew, term, trunc, info


def test_subtask_done_rate_counts_episodes_where_the_predicate_held_at_any_step(cfg_factory):
    cfg = cfg_factory("ppo", num_envs=4)
    cfg.ppo.num_steps = 20  # two 10-step episodes per env and iteration
    tr = Trainer(cfg, _ReachOnceEnv(4, max_episode_steps=10, grab_radius=0.0))
    m = tr.iterate()
    assert m["episodes"] == 8 and m["subtask_done_rate"] == pytest.approx(2 / 8)
    assert sum(tr.state_dict()["episodes"][3]) == 2.0
