"""The scripted teachers' ``pacing``: ``timed`` (minimum-jerk commands along each phase's duration) and ``feedback``
(the command follows from the current state, a phase ends when its goal is met).

A unit test on a hand-made plan with a stand-in scene (what the command is, when phases end), a demo of every
registered task's teacher with ``feedback`` pacing, and `demos synth --pacing` through the CLI.
"""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from dexteach import TASKS
from dexteach.demos import load_demos
from dexteach.demos.record import RATE_HZ, TRACKING_TO_SIM, Recorder
from dexteach.demos.teachers import make_teacher, synth_episode
from dexteach.demos.teachers.base import FEEDBACK_LEAD, Goal, Phase, Teacher

torch.set_num_threads(1)
GOAL = np.array([[0.5, 0.1, 0.8], [0.5, -0.1, 0.8]])


class _View:
    """Stands in for a `SceneView`: the two hand centres, set by the test."""

    def __init__(self, pos: np.ndarray):
        self.pos = pos.copy()

    def hand_pos(self, side: str) -> np.ndarray:
        return self.pos[0 if side == "right" else 1].copy()


class _OneGoal(Teacher):
    task = "close_door"

    def phases(self, view):
        return [Phase("go", 1.0, lambda v: Goal(GOAL.copy())), Phase("wait", 1.0, None)]


def _palm(frame, side: str) -> np.ndarray:
    return getattr(frame, side).palm[:3]


def test_feedback_command_leads_the_current_hands_and_a_phase_ends_when_its_goal_is_met():
    t = _OneGoal(0, 0, noise_mm=0.0, pacing="feedback")
    start = GOAL - [0.2, 0.0, 0.0]  # 0.2 m short of the goal in x
    view = _View(start)
    t(view, 0)  # anchors the calibration: the first frame commands the start
    step = lambda k: t(view, k)  # noqa: E731

    def commanded(frame, h):  # the sim-frame command behind a tracking-frame palm position
        return t._start[h] + TRACKING_TO_SIM @ (_palm(frame, "right" if h == 0 else "left") - t.origin[h])

    # hands that do not move: the same state gives the same command whatever the time (a timed command moves on)
    a, b = step(12), step(24)
    for h in (0, 1):
        assert commanded(a, h) == pytest.approx(start[h] + [FEEDBACK_LEAD, 0.0, 0.0], abs=1e-9)
        assert commanded(b, h) == pytest.approx(commanded(a, h), abs=1e-9)
    # halfway there: the command still leads the hands by the same step
    view.pos = start + [0.1, 0.0, 0.0]
    c = step(30)
    assert commanded(c, 0) == pytest.approx(view.pos[0] + [FEEDBACK_LEAD, 0.0, 0.0], abs=1e-9)
    assert t._plan[t._idx].name == "go"
    # at the goal, after half the phase's duration: the next phase begins (a timed plan would wait for 1 s)
    view.pos = GOAL.copy()
    step(int(0.6 * RATE_HZ))
    assert t._plan[t._idx].name == "wait"
    # never at the goal: the phase ends after 1.5 times its duration
    t2, far = _OneGoal(0, 0, noise_mm=0.0, pacing="feedback"), _View(start)
    t2(far, 0)
    t2(far, int(1.4 * RATE_HZ))
    assert t2._plan[t2._idx].name == "go"
    t2(far, int(1.55 * RATE_HZ))
    assert t2._plan[t2._idx].name == "wait"


def test_timed_command_follows_the_clock_not_the_state():
    t = _OneGoal(0, 0, noise_mm=0.0, pacing="timed")
    view = _View(GOAL - [0.2, 0.0, 0.0])
    t(view, 0)
    a, b = t(view, 12), t(view, 24)  # the same state, later: the command has moved on
    assert np.linalg.norm(_palm(b, "right") - _palm(a, "right")) > 0.01


def test_unknown_pacing_is_one_clear_error():
    from dexteach.errors import DexteachError

    with pytest.raises(DexteachError, match="pacing"):
        make_teacher("close_door", 0, 0, pacing="clockwork")


@pytest.mark.parametrize("task_name,k", [(name, k) for k, name in enumerate(TASKS)])
def test_feedback_teacher_demo_reaches_and_its_reward_rises(task_name, k):
    from dexteach.tasks import make_vec

    task = make_vec(task_name, 1, nthread=1)
    teacher = make_teacher(task_name, k, seed=k, pacing="feedback")
    ep = synth_episode(Recorder(task, "thesis"), teacher, seed=k)
    q = ep.num_steps // 4
    assert ep.rewards[-q:].mean() > ep.rewards[:q].mean()
    assert ep.subtask.any() and ep.subtask[0] == 0 and np.all(np.diff(ep.subtask) >= 0)


def test_synth_pacing_is_stored_in_the_file(tmp_path):
    out = tmp_path / "fb.hdf5"
    r = subprocess.run([sys.executable, "-m", "dexteach.cli", "demos", "synth", "--task", "close_door", "--count", "1",
                        "--max-steps", "20", "--hold-steps", "0", "--pacing", "feedback", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert load_demos(out).config["pacing"] == "feedback"
    info = subprocess.run([sys.executable, "-m", "dexteach.cli", "demos", "info", str(out), "--json"],
                          capture_output=True, text=True, timeout=300)
    assert json.loads(info.stdout)["pacing"] == "feedback"
