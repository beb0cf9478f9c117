import math

import numpy as np
import pytest

from dexteach.rl import ArrayDemos, StuckReplay, SubtaskCurriculum, ToyVecEnv, Trainer, human_return, is_stuck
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


def test_threshold_from_demos_is_weight_times_human_return(cfg_factory):
    tr = _trainer(cfg_factory, weight=(0.5,))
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
    tr = _trainer(cfg_factory, weight=(0.5,))
    tr.env.reward_range = (-1.0, 1.0)
    assert tr.plugins[0].thresholds(tr) == [pytest.approx(10.0)]
    tr.plugins[0].on_start(tr)
    ev = next(e for e in tr.events if e["event"] == "thresholds")
    assert ev["thresholds"] == [pytest.approx(10.0)] and ev["printed"] == [pytest.approx(10.0)]
    assert ev["human_returns"] == [pytest.approx(20.0)] and ev["formula"] == ["w_p*r_h"]


def test_offset_form_restores_the_old_thresholds(cfg_factory):
    tr = _trainer(cfg_factory, weight=(0.5,), threshold_form="offset")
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
