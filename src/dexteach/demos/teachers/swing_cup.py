"""stub"""
from dexteach.demos.teachers.base import Teacher


class SwingCupTeacher(Teacher):
    task = "swing_cup"
