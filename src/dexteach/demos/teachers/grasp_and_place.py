"""Grasp and Place teacher: bring the cube (left hand, -y) and the bucket (right hand, +y) together.

Strategies (k mod 3), all pushes rather than grasps (a non-expert at a tracker rarely manages a clean grasp):

0. the right hand dips its fingers into the bucket and holds it; the left hand rakes the cube over to it;
1. the left hand cups the cube and holds it; the right hand shoves the bucket over to the cube;
2. both hands push their objects towards the middle, the left starting late, with a high approach path.
"""

from __future__ import annotations

import numpy as np

from dexteach.demos.teachers.base import Goal, Phase, Teacher, fingers

RAKE = fingers(1.45, curl=0.3, thumb=0.8)
CUP = fingers(1.0, thumb=0.7)
DIP = fingers(1.3, curl=0.4, thumb=0.9)
HALF = fingers(0.5, thumb=0.4)
#: how far from the bucket's axis the right hand comes down before a shove (m): its rim is 5.5 cm out, and a
#: hand lowered closer catches it with its curled fingers and tips the light bucket over (at 0.085, `demos
#: synth --count 6`, seeds 0 and 1: 3/6 and 2/6 succeed, 1/6 and 3/6 under the 600 1/s reference base model
#: of before 1cff4fd; at 0.12: 5/6, 5/6, 3/6, 2/6; seed 0 under today's `physics=reference`: 5/6)
CLEAR = 0.12


class GraspAndPlaceTeacher(Teacher):
    """See the module docstring."""

    task = "grasp_and_place"
    manipulation_phases = ("rake cube over", "shove bucket over", "both push to the middle")

    def phases(self, view) -> list[Phase]:
        bucket, cube = (lambda: view.handle(0)), (lambda: view.handle(1))
        j = self.jitter
        hover_r, hover_l = j(0.008) + [0, 0, 0.08], j(0.008) + [0, 0, 0.08 + (0.06 if self.strategy == 2 else 0)]

        def toward(a, b):  # unit xy direction from a to b
            d = (b - a) * [1, 1, 0]
            return d / max(np.linalg.norm(d), 1e-6)

        def hold_bucket(fl=DIP, dz=0.02):
            return bucket() + [0, 0, dz], fl

        def hold_cube(fl=CUP, dz=0.035):
            return cube() + [0, 0, dz], fl

        def push(obj, other, side_off, depth):
            o = obj()
            d = toward(o, other())
            return o - d * side_off + d * depth + [0, 0, 0.005]

        s = self.strategy
        lead = 0.06 + float(self.rng.uniform(0.0, 0.02))  # how far ahead of the object the pushing hand aims
        ph: list[Phase] = []
        if s == 0:
            ph += [Phase("right over bucket", self.dur(1.0), lambda v: Goal(
                np.stack([bucket() + hover_r, cube() + [0, -0.08, 0.12]]), ("tips", "tips"),
                np.stack([HALF, HALF])))]
            ph += self.hesitate()
            ph += [Phase("dip into bucket, left behind cube", self.dur(1.0), lambda v: Goal(
                np.stack([hold_bucket()[0], push(cube, bucket, 0.075, 0.0) + [0, 0, 0.03]]), ("tips", "tips"),
                np.stack([DIP, RAKE])))]
            ph += [Phase("lower rake", self.dur(0.6), lambda v: Goal(
                np.stack([hold_bucket()[0], push(cube, bucket, 0.065, 0.0)]), ("tips", "tips"),
                np.stack([DIP, RAKE])))]
            ph += self.glitch(hand=1)
            ph += [Phase("rake cube over", self.dur(3.0), lambda v: Goal(
                np.stack([hold_bucket()[0], push(cube, bucket, 0.04, lead)]), ("tips", "tips"),
                np.stack([DIP, RAKE])))]
        elif s == 1:
            ph += [Phase("left over cube, right beside bucket", self.dur(1.0), lambda v: Goal(
                np.stack([bucket() + [0, 0.09, 0.1], cube() + hover_l]), ("tips", "tips"), np.stack([HALF, HALF])))]
            ph += [Phase("cup cube, lower right", self.dur(1.0), lambda v: Goal(
                np.stack([push(bucket, cube, CLEAR, 0.0), hold_cube()[0]]), ("tips", "tips"),
                np.stack([RAKE, CUP])))]
            ph += self.glitch(hand=0)
            ph += self.hesitate()
            ph += [Phase("shove bucket over", self.dur(3.2), lambda v: Goal(
                np.stack([push(bucket, cube, 0.06, lead), hold_cube()[0]]), ("tips", "tips"),
                np.stack([RAKE, CUP])))]
        else:
            ph += [Phase("high approach", self.dur(1.2), lambda v: Goal(
                np.stack([bucket() + [0, 0.09, 0.14], cube() + [0, -0.09, 0.16]]), ("tips", "tips"),
                np.stack([HALF, HALF])))]
            ph += [Phase("right down beside bucket", self.dur(0.8), lambda v: Goal(
                np.stack([push(bucket, cube, CLEAR, 0.0), cube() + [0, -0.08, 0.1]]), ("tips", "tips"),
                np.stack([RAKE, HALF])))]
            ph += [Phase("left down behind cube", self.dur(0.9), lambda v: Goal(
                np.stack([push(bucket, cube, CLEAR, 0.0), push(cube, bucket, 0.065, 0.0)]), ("tips", "tips"),
                np.stack([RAKE, RAKE])))]
            ph += self.glitch()
            ph += [Phase("both push to the middle", self.dur(2.6), lambda v: Goal(
                np.stack([push(bucket, cube, 0.06, lead), push(cube, bucket, 0.04, lead)]), ("tips", "tips"),
                np.stack([RAKE, RAKE])))]
        ph += [Phase("settle", self.dur(0.6), None)]
        return ph
