"""Contact and constraint pool sizes of the MuJoCo Warp backend (plain Python: importable without warp).

MuJoCo Warp allocates contacts (``nconmax`` per world, pooled over worlds as ``naconmax``) and constraint rows
(``njmax``, a hard cap per world) up front; beyond them it goes on with wrong physics. Each task declares its
`PoolSize` (``BimanualTask.warp_pool``), picked from counts measured on the C engine (mujoco 4.0.1, forearm
collision on, 64 envs x 300 control steps of uniform random actions, seed 0): the peak mean contacts per world
over the pool (C counts; MuJoCo Warp can make a few more, e.g. 3 instead of 1 for the forearm mesh on the table),
the most contacts in one world and the most constraint rows (nefc) in one world. Margins: nconmax ~1.5-2.5x the
pool peak (the pooled mean is smooth at thousands of worlds), ncon_world ~1.5x the single-world max, njmax ~1.3x
the single-world nefc max (rounded up to 16). The tasks' pools were sized under their physics of 2026-12-21
(``physics="dexteach"``); each task notes the same counts under today's default. Re-check at 4k+ worlds on a GPU.
"""

from __future__ import annotations

import os
from dataclasses import dataclass


@dataclass(frozen=True)
class PoolSize:
    """Contact and constraint pools of one task (per world; ``ncon_world`` floors the pooled contact buffer)."""

    nconmax: int
    """Contacts per world, pooled over worlds: ``naconmax = nconmax * num_envs`` (a world may use more)."""
    njmax: int
    """Constraint rows per world (hard cap)."""
    ncon_world: int
    """Most contacts one world may need; the pool is never smaller (matters for few worlds)."""

    def resolve(self, num_envs: int, nconmax: int | None = None, njmax: int | None = None,
                naconmax: int | None = None) -> tuple[int, int, int]:
        """(nconmax, njmax, naconmax) for ``num_envs`` worlds.

        Explicit arguments win, then the environment variables ``DEXTEACH_WARP_NCONMAX``, ``DEXTEACH_WARP_NJMAX``
        and ``DEXTEACH_WARP_NACONMAX``, then these sizes.
        """
        env = os.environ.get
        ncon = int(nconmax or env("DEXTEACH_WARP_NCONMAX") or self.nconmax)
        nj = int(njmax or env("DEXTEACH_WARP_NJMAX") or self.njmax)
        nacon = naconmax or env("DEXTEACH_WARP_NACONMAX")
        if nacon is None:
            floor = self.ncon_world if nconmax is None and not env("DEXTEACH_WARP_NCONMAX") else ncon
            nacon = max(ncon * num_envs, floor)
        return ncon, nj, int(nacon)


#: Models without measured pools: the notes' generic choice for the bimanual scene with random actions.
DEFAULT_POOL = PoolSize(nconmax=24, njmax=192, ncon_world=48)
