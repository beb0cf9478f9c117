"""Close the Door (inward) teacher: push both open leaves shut by their handle bars, following the arcs.

The hands start outside the leaves, palms facing them. A person watches the leaf angles and keeps the
fingers on the bar while it swings towards the centre. Strategies (k mod 3):

0. lightly bent fingers on the bar, both hands together;
1. fingers curled around the bar, the right hand first, the left one catching up;
2. lightly bent hand that turns (yaw) with the leaf, pushing a little high on the bar, the left hand first.
"""

from __future__ import annotations

import numpy as np

from dexteach.demos.teachers.base import Goal, Phase, Teacher, fingers, palms_facing_quat

CURL = fingers(0.9, thumb=0.3)
LIGHT = fingers(0.6, thumb=0.2)


class CloseDoorTeacher(Teacher):
    """See the module docstring."""

    task = "close_door"
    manipulation_phases = ("one hand pushes first", "push closed")

    def palm_quat(self, side: str) -> np.ndarray:
        """Palms facing each other."""
        return palms_facing_quat(side)

    def phases(self, view) -> list[Phase]:
        s = self.strategy
        fl = CURL if s == 1 else LIGHT
        dz = 0.03 if s == 2 else float(self.rng.uniform(-0.03, 0.03))
        follow_yaw = s == 2

        def normal(h: int) -> tuple[np.ndarray, float]:
            phi = view.qpos(f"door_hinge_{'right' if h == 0 else 'left'}")
            return np.array([np.cos(phi), np.sin(phi) if h == 0 else -np.sin(phi), 0.0]), phi

        def goal(off_r: float, off_l: float):
            pos, yaw = [], []
            for h, off in enumerate((off_r, off_l)):
                n, phi = normal(h)
                pos.append(view.handle(h) + n * off + [0, 0, dz])
                yaw.append((np.pi / 2 - phi) * (-1 if h == 0 else 1) if follow_yaw else 0.0)
            return Goal(np.stack(pos), ("tips", "tips"), np.stack([fl, fl]), np.array(yaw))

        lead = {0: (0.0, 0.0), 1: (0.0, 1.0), 2: (1.0, 0.0)}[s]  # which hand waits (1 = late)
        ph = [Phase("approach the bars", self.dur(0.8), lambda v: goal(0.05, 0.05))]
        ph += self.hesitate()
        # brief touches and a firm push leave the demo slack in the 250-step episode: under today's physics (a
        # sixth of the force, top speed 0.28 m/s) the plan of 2026-12-21 (touch 0.6 s, first hand 1.0 s, 12 cm)
        # succeeded in its last steps and clones a little slower ran out of time (docs/results/bc/README.md)
        ph += [Phase("touch the bars", self.dur(0.2), lambda v: goal(0.02, 0.02))]
        if any(lead):
            ph += [Phase("one hand pushes first", self.dur(0.4),
                         lambda v: goal(0.02 - 0.05 * (1 - lead[0]), 0.02 - 0.05 * (1 - lead[1])))]
        ph += self.glitch()
        # the aim 16 cm past the bars: a firm push (at 5 cm the leaves closed too slowly against the hinge spring and
        # the damped bases: 0/6 demos succeeded there under the 600 1/s base model, 6/6 at 12 cm)
        ph += [Phase("push closed", self.dur(2.2), lambda v: goal(-0.16, -0.16))]
        ph += [Phase("hold", self.dur(0.4), None)]
        return ph
