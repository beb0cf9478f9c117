"""Scripted imperfect teachers, one per task (see `dexteach.demos.teachers.base`), and `synth_episode`.

``make_teacher(task, k, seed)`` gives demonstrator ``k``'s teacher; `synth_episode` records one demonstration
through the same retargeting, PD and recording path as a live device (`dexteach.demos.record.Recorder`).
"""

from __future__ import annotations

from dexteach.demos.record import Recorder, record_episode
from dexteach.demos.teachers.base import Goal, Phase, Teacher, fingers
from dexteach.demos.teachers.close_door import CloseDoorTeacher
from dexteach.demos.teachers.grasp_and_place import GraspAndPlaceTeacher
from dexteach.demos.teachers.open_scissors import OpenScissorsTeacher
from dexteach.demos.teachers.swing_cup import SwingCupTeacher
from dexteach.errors import check_choice

TEACHERS: dict[str, type[Teacher]] = {
    cls.task: cls for cls in (GraspAndPlaceTeacher, OpenScissorsTeacher, CloseDoorTeacher, SwingCupTeacher)
}


def make_teacher(task: str, k: int = 0, seed: int = 0, **kwargs) -> Teacher:
    """Demonstrator ``k`` (strategy ``k mod num_strategies``) of ``task``."""
    check_choice("task", task, TEACHERS)
    return TEACHERS[task](k, seed, **kwargs)


def synth_episode(recorder: Recorder, teacher: Teacher, seed: int | None = None, *, hold_steps: int | None = 15,
                  start_state=None, subtask: int | None = None):
    """Record one synthetic demonstration.

    It stops ``hold_steps`` steps after the goal first holds (success; the reach predicate for a reach demo), when
    the teacher's plan ends, or at the recorder's limit; ``hold_steps=None`` ignores the goal (the plan runs to its
    end). ``start_state`` / ``subtask``: start from a saved flat state and record only that subtask (a teacher
    asked for "manipulation" skips its reach phases).
    """
    teacher.budget_s = 0.97 * recorder.max_steps / 60.0
    teacher.start_subtask = int(subtask or 0)
    return record_episode(recorder, teacher, seed=seed, teacher=teacher.name, source="synthetic",
                          on_step=lambda r, res: "stop" if teacher.finished else None,
                          start_state=start_state, subtask=subtask, hold_steps=hold_steps)


__all__ = ["TEACHERS", "Goal", "Phase", "Teacher", "fingers", "make_teacher", "synth_episode"]
