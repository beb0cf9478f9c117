"""Swing the Cup teacher: turn the mug 90 degrees about +z with the two handles.

Turning +z moves the right (+y) handle towards -x and the left (-y) handle towards +x: the right hand's
fingertips push the +x side of its handle, the left hand reaches past its outer post (wide, so the thumb
clears it), curls its fingers there and closes in behind the post, so the two forces make a couple (no net
shove). Both act low, at heights fixed at the start (a person does not chase a tilting cup upwards), and turn
*together* like one grip: both targets rotate about the cup's start axis by the same arc angle and the hands
yaw with it, in strokes up to ~90-100 degrees. A person watches the handles: the aim runs ahead of the arc by
what the cup lags (the PD is slow), and eases off as the cup reaches the goal. Strategies (k mod 3):
0. both hands in step; 1. the left hand lags the turn by a few degrees; 2. the right hand re-grasps half way
(lets go, then puts its fingers back behind the handle where it sees it) while the left holds.
"""

from __future__ import annotations

import numpy as np

from dexteach.demos.teachers.base import Goal, Phase, Teacher, fingers, palms_facing_quat

PUSH = fingers(0.3, thumb=0.3)
REACH = fingers(0.2, thumb=0.2)
HOOK = fingers(1.4, thumb=0.6)


class SwingCupTeacher(Teacher):
    """See the module docstring."""

    task = "swing_cup"
    manipulation_phases = ("turn to",)

    def palm_quat(self, side: str) -> np.ndarray:
        """Palms facing each other."""
        return palms_facing_quat(side)

    def phases(self, view) -> list[Phase]:
        s, rad = self.strategy, np.radians
        c0 = view.sensor("cup_pos")  # the turn axis and the heights are read once, at the start
        a0 = [float(np.arctan2(*(view.handle(h) - c0)[1::-1])) for h in (0, 1)]
        z_r, z_l = c0[2] + 0.052 + self.jitter(0.003, 1)[0], c0[2] + 0.062 + self.jitter(0.003, 1)[0]

        def arc(h: int, a: float, r: float, z: float) -> np.ndarray:  # a: degrees from the handle's start angle
            b = a0[h] + rad(a)
            return c0 + [r * np.cos(b), r * np.sin(b), z - c0[2]]

        def cup_turn(v) -> float:  # the cup's live turn about z (degrees): a person watches the handles
            d = v.handle(0) - v.sensor("cup_pos")
            return float(np.degrees((np.arctan2(d[1], d[0]) - a0[0] + np.pi) % (2 * np.pi) - np.pi))

        # per hand: (arc offset deg, radius, height, fingers) for each stage
        right = {"stage": (-40, 0.11, z_r + 0.02, REACH), "push": (-8, 0.075, z_r, PUSH),
                 "off": (-30, 0.12, z_r + 0.03, REACH)}
        left = {"out": (5, 0.18, z_l + 0.05, REACH), "past": (-30, 0.19, z_l + 0.05, REACH),
                "curl": (-30, 0.15, z_l, HOOK), "hook": (-35, 0.06, z_l, HOOK)}

        def goal(rs: str, ls: str, pr: float = 0.0, pl: float = 0.0):  # pr, pl: the hands' arc angles (deg)
            (ar, r_r, zr, fr), (al, r_l, zl, fl) = right[rs], left[ls]
            return Goal(np.stack([arc(0, ar + pr, r_r, zr), arc(1, al + pl, r_l, zl)]), ("mf", "tips"),
                        np.stack([fr, fl]), rad(np.array([pr, pl])))

        def turn(a: float, lag: float = 0.0):  # both hands at arc angle a (deg); ahead of it by what the cup lags
            def g(v):
                p = a + min(30.0, 0.8 * max(0.0, a - cup_turn(v)))
                return goal("push", "hook", p - max(lag, 0), p + min(lag, 0))
            return g

        lag = -4.0 - float(self.rng.uniform(0, 3)) if s == 1 else float(self.rng.uniform(-2, 2))
        end = float(self.rng.uniform(92, 102))
        ph = [Phase("approach, left out", self.dur(0.4), lambda v: goal("stage", "out"))]
        ph += [Phase("left reaches past its post", self.dur(0.4), lambda v: goal("push", "past"))]
        ph += self.hesitate(0.4)
        ph += [Phase("curl the left fingers", self.dur(0.3), lambda v: goal("push", "curl"))]
        ph += [Phase("hook the left post", self.dur(0.5), lambda v: goal("push", "hook"))]
        strokes = [end * (i + 1) / 5 for i in range(5)]
        for i, a in enumerate(strokes):
            if s == 2 and i == 2:  # re-grasp: the right hand lets go, then comes back behind the handle
                prev = strokes[i - 1]
                ph += [Phase("right lets go", self.dur(0.3), lambda v, p=prev: goal("off", "hook", p, p))]
                ph += [Phase("right back behind the handle", self.dur(0.35),
                             lambda v, p=prev: goal("push", "hook", min(p, cup_turn(v) + 2), p))]
            if i == 1:
                ph += self.glitch(p=0.5)
            ph += [Phase(f"turn to {a:.0f}", self.dur(0.42), turn(a, lag))]
        ph += [Phase("ease off at the goal and hold", self.dur(0.6), turn(end))]
        return ph
