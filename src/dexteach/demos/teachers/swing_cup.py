"""Swing the Cup teacher: turn the mug 90 degrees about +z with the two handles.

Turning +z moves the right (+y) handle towards -x and the left (-y) handle towards +x. The fingers point
towards -x, so the right hand pushes its handle's outer post with the fingertips, while the left hand reaches
past its post, curls its fingers behind it and pulls. Both follow the handles' arc (closed loop on the
handle positions). Strategies (k mod 3): 0. the left hand starts pulling, the right joins soon; 1. the left hand
pulls longer alone, the right joins later and pushes low; 2. the right hand pushes first with a wide
approach, the left catches up.
"""

from __future__ import annotations

import numpy as np

from dexteach.demos.quat import quat_mul, quat_to_matrix, rotvec_to_quat
from dexteach.demos.skeleton import NEUTRAL_PALM_QUAT
from dexteach.demos.teachers.base import Goal, Phase, Teacher, fingers

PUSH = fingers(0.3, thumb=0.3)
REACH = fingers(0.2, thumb=0.2)
HOOK = fingers(1.4, thumb=0.6)
POST = 0.09  # handle post radius from the cup axis


class SwingCupTeacher(Teacher):
    """See the module docstring."""

    task = "swing_cup"

    def palm_quat(self, side: str) -> np.ndarray:
        """Palms facing each other."""
        distal = -quat_to_matrix(NEUTRAL_PALM_QUAT)[:, 2]
        s = 1.0 if side == "right" else -1.0
        return quat_mul(rotvec_to_quat(distal * s * np.pi / 2), NEUTRAL_PALM_QUAT)

    def phases(self, view) -> list[Phase]:
        s = self.strategy
        cup = lambda: view.sensor("cup_pos")  # noqa: E731
        dz = {0: 0.0, 1: -0.012, 2: 0.01}[s] + float(self.rng.uniform(-0.005, 0.005))

        def frame(h: int):  # post position and the +z tangent there
            c = cup()
            r = (view.handle(h) - c) * [1, 1, 0]
            u = r / max(np.linalg.norm(r), 1e-6)
            t = np.array([-u[1], u[0], 0.0])
            return c * [1, 1, 0] + u * POST + [0, 0, view.handle(h)[2] + dz], u, t

        def right(stage: float):  # 0 = behind the post (+x side), 1 = pushing
            p, u, t = frame(0)
            wide = 0.03 if s == 2 else 0.0
            return p - t * (0.045 - 0.06 * stage) + u * (0.01 + wide * (1 - stage))

        def left(stage: float):  # 0 = reaching past, 1 = hooked, 2 = pulling
            p, u, t = frame(1)
            if stage < 1:
                return p + u * 0.03 - t * 0.04
            return p - t * (0.02 - 0.05 * (stage - 1)) - u * 0.005

        def goal(rs, ls, fr=PUSH, fl=REACH):
            return Goal(np.stack([right(rs), left(ls)]), ("tips", "tips"), np.stack([fr, fl]))

        ph = [Phase("reach the handles", self.dur(1.0), lambda v: goal(0.0, 0.0))]
        ph += self.hesitate()
        ph += [Phase("hook the left post", self.dur(0.6), lambda v: goal(0.0, 1.0, fl=HOOK))]
        ph += [Phase("left pulls first", self.dur(0.8 if s == 1 else 0.4), lambda v: goal(0.0, 1.5, fl=HOOK))]
        if s == 2:
            ph += [Phase("right pushes first", self.dur(0.8), lambda v: goal(0.6, 1.0, fl=HOOK))]
        ph += self.glitch()
        ph += [Phase("turn", self.dur(3.0), lambda v: goal(1.0, 2.0, fl=HOOK))]
        ph += [Phase("hold", self.dur(0.4), None)]
        return ph
