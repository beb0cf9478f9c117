"""stub"""
from dexteach.demos.teachers.base import Teacher


class CloseDoorTeacher(Teacher):
    task = "close_door"
