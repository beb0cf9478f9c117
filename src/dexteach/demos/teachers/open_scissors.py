"""Open the Scissors teacher: push the two handle rings apart about the vertical hinge.

Both hands are right-hand models, palm down, fingers towards -x: the right hand's index finger and the left
hand's little finger are the ones next to the 3 cm gap between the rings. Strategies (k mod 3):

0. the right index points down into the gap and pushes the moving ring towards +y; the left hand presses the
   fixed ring onto the table;
1. mirrored: the left little finger pushes the fixed ring towards -y while the right hand pins the moving ring;
2. both fingers in the gap, spreading the rings apart, after a hesitant re-grasp.
"""

from __future__ import annotations

import numpy as np

from dexteach.demos.teachers.base import Goal, Phase, Teacher, fingers

PRESS = fingers(1.0, thumb=0.8)
R_POINT = L_POINT = fingers(1.5, curl=0.0, thumb=1.0)  # fingers straight down: one in the gap, the rest on the ring


class OpenScissorsTeacher(Teacher):
    """See the module docstring."""

    task = "open_scissors"

    def phases(self, view) -> list[Phase]:
        hr, hl = (lambda: view.handle(0)), (lambda: view.handle(1))
        j = self.jitter
        dz = 0.05 + float(self.rng.uniform(0.0, 0.04))
        gap = lambda: 0.5 * (hr() + hl())  # noqa: E731
        s = self.strategy
        push_r, push_l = s in (0, 2), s in (1, 2)
        fr = R_POINT if push_r else PRESS
        fl = L_POINT if push_l else PRESS

        def pos(lower: float, push: float):
            g = gap()
            right = (g + [0.01, 0.0, 0.0] + [0, push, lower]) if push_r else hr() + [0, 0, lower - 0.008]
            left = (g + [0.01, 0.0, 0.0] + [0, -push, lower]) if push_l else hl() + [0, 0, lower - 0.008]
            if push_r and push_l:
                right, left = right + [0, 0.008, 0], left - [0, 0.008, 0]
            return np.stack([right + j(0.002) * [1, 1, 0], left])

        poi = ("ff" if push_r else "tips", "lf" if push_l else "tips")
        ph = [Phase("hover over the rings", self.dur(1.0), lambda v: Goal(pos(dz + 0.02, 0.0), poi,
                                                                          np.stack([fr, fl])))]
        ph += self.hesitate()
        if s == 2:  # re-grasp: go down, lift again, go down
            ph += [Phase("first try", self.dur(0.6), lambda v: Goal(pos(0.01, 0.0), poi, np.stack([fr, fl]))),
                   Phase("re-grasp", self.dur(0.5), lambda v: Goal(pos(0.04, 0.0), poi, np.stack([fr, fl])))]
        ph += [Phase("fingers into the gap", self.dur(0.8), lambda v: Goal(pos(0.008, 0.0), poi,
                                                                           np.stack([fr, fl])))]
        ph += self.glitch(hand=1 if push_r else 0)
        ph += [Phase("push the rings apart", self.dur(1.2), lambda v: Goal(pos(0.004, 0.035), poi,
                                                                           np.stack([fr, fl])))]
        ph += [Phase("hold", self.dur(0.3), None)]
        return ph
