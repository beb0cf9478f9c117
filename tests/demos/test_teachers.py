"""Each task's scripted imperfect teacher: reward rises over the demo (one short demo per task, fixed seed)."""

import numpy as np
import pytest
import torch

from dexteach import TASKS
from dexteach.demos.record import Recorder, SceneView
from dexteach.demos.teachers import TEACHERS, make_teacher, synth_episode

torch.set_num_threads(1)
# (task, k): demo k of `dexteach demos synth --seed 0` (teacher k, seed k), one per registered task; k is the task's
# place in the registry, so the cases spread over the strategies (k mod num_strategies)
CASES = [(name, k) for k, name in enumerate(TASKS)]


@pytest.mark.parametrize("task_name,k", CASES)
def test_teacher_demo_reward_rises(task_name, k):
    from dexteach.tasks import make_vec

    task = make_vec(task_name, 1, nthread=1)
    teacher = make_teacher(task_name, k, seed=k)
    ep = synth_episode(Recorder(task, "thesis"), teacher, seed=k)
    q = ep.num_steps // 4
    assert ep.rewards[-q:].mean() > ep.rewards[:q].mean()
    assert ep.subtask.any() and ep.subtask[0] == 0  # the reach predicate held at some point
    assert np.all(np.diff(ep.subtask) >= 0)  # labels only move forward
    assert ep.teacher == teacher.name and ep.hand_valid.any()


def test_swing_cup_teacher_turns_without_tipping():
    from dexteach.tasks import make_vec

    task = make_vec("swing_cup", 1, nthread=1)
    ep = synth_episode(Recorder(task, "thesis"), make_teacher("swing_cup", 1, seed=1), seed=1)  # the lagging hand
    assert ep.succeeded and not ep.terminations.any()  # within 45 deg of the goal; the cup never fell
    q = task.quantities().obj_quat[0]
    assert float(q[1:3].norm()) < np.sin(np.radians(10))  # still upright at the end (tilt < 20 deg)


def test_teachers_registered_and_distinct():
    assert set(TEACHERS) == set(TASKS)  # every simulator task has a teacher
    a, b = make_teacher("close_door", 0, 0), make_teacher("close_door", 1, 0)
    assert a.strategy != b.strategy and a.name != b.name


@pytest.mark.parametrize("geometry", ["reference", "dexteach"])
def test_scissors_teacher_opens_either_scissors(geometry):
    """Demo 0 of `demos synth --task open_scissors --seed 0` succeeds on both scissors: the ring drag on the
    reference's solid rings (the gap plan fails there, 3/6 of the six demos, demo 0 among them), the gap plan on
    our earlier scissors (under their physics, `physics=dexteach`)."""
    from dexteach.tasks import make_vec

    extra = {} if geometry == "reference" else {"physics": "dexteach"}
    task = make_vec("open_scissors", 1, nthread=1, scissors_geometry=geometry, **extra)
    teacher = make_teacher("open_scissors", 0, seed=0)
    ep = synth_episode(Recorder(task, "thesis"), teacher, seed=0)
    assert ep.succeeded
    names = [p.name for p in make_teacher("open_scissors", 0, seed=0).phases(SceneView(task))]
    assert ("drag the moving ring" in names) == (geometry == "reference")
