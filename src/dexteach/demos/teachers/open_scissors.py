"""stub"""
from dexteach.demos.teachers.base import Teacher


class OpenScissorsTeacher(Teacher):
    task = "open_scissors"
