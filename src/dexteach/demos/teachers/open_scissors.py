"""Open the Scissors teacher: spread the two handle rings about the vertical hinge (push or drag the moving one).

Both hands are right-hand models, palm down, fingers towards -x: the right hand's index finger and the left
hand's little finger are the ones next to the 3 cm gap between the rings. Opening (theta up) swings the moving
(right, +y) ring towards +y. The episode is short (2.5 s), so a person goes fairly straight for the gap.
Strategies on our scissors (`scissors_geometry="dexteach"`; the reference scissors: `_ring_phases`), k mod 3:

0. the right index finger goes down into the gap and pushes the moving ring towards +y; the left hand presses
   the fixed ring onto the table;
1. the right hand first presses its fingertips onto the moving ring and tries to drag it sideways (it slips),
   then lifts, puts the index finger into the gap and pushes, overshooting;
2. a hesitant re-grasp: the index finger lands on top of the ring, lifts, then goes into the gap from a high
   detour and pushes; the left hand holds the fixed ring with its little finger hooked into the gap.
"""

from __future__ import annotations

import numpy as np

from dexteach.demos.joints import JOINT_INDEX
from dexteach.demos.teachers.base import Goal, Phase, Teacher, fingers

PRESS = fingers(1.0, thumb=0.8)
POINT = fingers(1.5, curl=0.7, thumb=1.0)  # a fist with the index finger pointing straight down
POINT[JOINT_INDEX["FFJ1"]] = 0.0
REST = fingers(1.3, curl=0.4, thumb=0.9)
FLAT = fingers(0.9, curl=0.5, thumb=0.6)
TABLE_Z = 0.6
RING_LEAD = 0.11  # m: how far ahead of the moving ring's handle point (+y) the drag commands the fingertips
RING_TOUCH = 0.006  # m above the handle point (2 mm below the ring's top): the drag's fingertip height


class OpenScissorsTeacher(Teacher):
    """See the module docstring."""

    task = "open_scissors"
    manipulation_phases = ("push the moving ring",)

    def phases(self, view) -> list[Phase]:
        if view.task.cfg.scissors_geometry == "reference":
            return self._ring_phases(view)
        hr, hl = (lambda: view.handle(0)), (lambda: view.handle(1))
        s = self.strategy
        j = self.jitter(0.003) * [1, 1, 0]
        reach = 0.075 + float(self.rng.uniform(0.0, 0.03)) + (0.02 if s == 1 else 0.0)  # how far the push goes
        fl = FLAT if s == 2 else PRESS

        def gap(dz: float, push: float = 0.0):
            """The right index tip: over / in the gap (beside the fixed ring, which stays put), pushed by ``push``."""
            f = hl()
            return np.array([f[0] + 0.012, f[1] + 0.043 + push, TABLE_Z + dz]) + j

        def hold_fixed(dz: float = -0.012):
            return hl() + ([0.0, 0.02, dz] if s == 2 else [0.01, -0.005, dz])

        def goal(right, left=None, fr=POINT, poi="ff"):
            left = hold_fixed() if left is None else left
            return Goal(np.stack([right, left]), (poi, "lf" if s == 2 else "tips"), np.stack([fr, fl]))

        ph = [Phase("reach over the gap", self.dur(0.6), lambda v: goal(gap(0.04), hold_fixed(0.02)))]
        ph += self.hesitate(p=0.3)
        if s == 1:  # drag by friction first: the fingertips slip over the ring
            ph += [Phase("press on the ring", self.dur(0.35), lambda v: goal(hr() + [0.0, 0.0, -0.008], fr=PRESS,
                                                                             poi="tips")),
                   Phase("drag (slips)", self.dur(0.3), lambda v: goal(hr() + [0.0, 0.03, -0.004], fr=PRESS,
                                                                       poi="tips")),
                   Phase("lift off", self.dur(0.25), lambda v: goal(gap(0.035)))]
        elif s == 2:  # lands on top of the ring, lifts, comes in from higher up
            ph += [Phase("first try (on the ring)", self.dur(0.3), lambda v: goal(gap(0.012, 0.012))),
                   Phase("re-grasp", self.dur(0.3), lambda v: goal(gap(0.06, -0.01)))]
        ph += [Phase("index into the gap", self.dur(0.45), lambda v: goal(gap(-0.004)))]
        ph += self.glitch(hand=1, p=0.3)
        ph += [Phase("push the moving ring", self.dur(0.9), lambda v: goal(gap(-0.004, reach)))]
        ph += [Phase("rest the fingers on the ring", self.dur(0.35), lambda v: goal(
            hr() + [0.0, -0.005, 0.012], fr=REST, poi="tips"))]
        return ph

    def _ring_phases(self, view) -> list[Phase]:
        """The plan for the reference scissors (`scissors_geometry="reference"`): drag the moving ring round.

        Their rings are solid and lie side by side with no gap a finger fits in, so the right hand's fingertips
        rest on the moving ring and drag it round the hinge by friction, the command leading the ring by
        ``lead`` along +y, while the left hand holds the fixed ring down. The tips aim just below the ring's top
        (``RING_TOUCH``): pressed down to the table the ring would drag on it instead.
        """
        hr, hl = (lambda: view.handle(0)), (lambda: view.handle(1))
        s = self.strategy
        j = self.jitter(0.003) * [1, 1, 0]
        lead = RING_LEAD + float(self.rng.uniform(0.0, 0.01))

        def on_ring(dz: float, ahead: float = 0.0):
            return hr() + np.array([0.0, ahead, dz]) + j

        def goal(right, left_dz=-0.012, fr=PRESS):
            return Goal(np.stack([right, hl() + [0.0, -0.01, left_dz]]), ("tips", "tips"), np.stack([fr, PRESS]))

        ph = [Phase("reach over the moving ring", self.dur(0.6), lambda v: goal(on_ring(0.04), 0.02))]
        ph += self.hesitate(p=0.3)
        if s == 1:  # too light a touch first: the fingertips slide over the ring
            ph += [Phase("touch the ring", self.dur(0.3), lambda v: goal(on_ring(RING_TOUCH + 0.006))),
                   Phase("drag (slips)", self.dur(0.3), lambda v: goal(on_ring(RING_TOUCH + 0.008, 0.03)))]
        elif s == 2:  # lands on the fixed ring first, lifts, moves over
            ph += [Phase("first try (the fixed ring)", self.dur(0.3), lambda v: goal(hl() + [0.0, 0.02, 0.01])),
                   Phase("re-grasp", self.dur(0.3), lambda v: goal(on_ring(0.05)))]
        ph += [Phase("fingertips onto the ring", self.dur(0.3), lambda v: goal(on_ring(RING_TOUCH)))]
        ph += self.glitch(hand=1, p=0.3)
        ph += [Phase("drag the moving ring", self.dur(1.0), lambda v: goal(on_ring(RING_TOUCH, lead)))]
        ph += [Phase("rest the fingers on the ring", self.dur(0.35), lambda v: goal(on_ring(0.012), fr=REST))]
        return ph
