"""Task objects rebuilt from primitives, with the sizes of the Bi-DexHands (PartNet-Mobility) assets.

Each builder adds one object to a scene spec and returns nothing; bodies, joints and the "handle" sites that
rewards use are named so tasks can look them up. Sizes are in metres (see the reference notes). The builders'
keyword defaults are the rig's own physics; the tasks pass the values of their config's ``physics`` set
(docs/simulator.md, "Difficulty parameters"). `combine_friction` applies PhysX's friction rule to what is built.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import mujoco
import numpy as np

from dexteach.sim.rig import COLLISION_BITS

G = mujoco.mjtGeom
WORLD = COLLISION_BITS["world"]
HAND_FRICTION = 1.0  # sliding friction of the hands' geoms (the gymnasium model) and of the tables and floor


def _geom(body: mujoco.MjsBody, **kw: object) -> mujoco.MjsGeom:
    kw.setdefault("contype", WORLD)
    kw.setdefault("conaffinity", WORLD)
    return body.add_geom(**kw)


def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def combine_friction(spec: mujoco.MjSpec, rule: str) -> None:
    """Give the colliding geoms built so far ``rule``'s friction against a hand, the table or the floor.

    ``max`` keeps MuJoCo's rule (the larger friction of the two geoms). ``average`` is PhysX's default: each geom
    whose sliding friction f is not `HAND_FRICTION` gets (f + 1) / 2 and priority 1, so its values win in its
    contacts. Priority also makes its condim (3) win over a fingertip's 4, so those contacts have no torsional
    friction, as in PhysX. Two such geoms meeting each other get the larger of their averages. Call it after the
    objects and before the hands are added.
    """
    if rule == "max":
        return
    for geom in spec.geoms:
        f = float(geom.friction[0])
        if (geom.contype or geom.conaffinity) and f != HAND_FRICTION:
            geom.priority = 1
            geom.friction = [(f + HAND_FRICTION) / 2, geom.friction[1], geom.friction[2]]


@functools.cache
def nominal_mass(builder: Callable[..., None]) -> float:
    """Mass in kg of the object `scissors`, `scissors_reference` or `cup` builds at its own density 500."""
    spec = mujoco.MjSpec()
    builder(spec, (0.0, 0.0, 0.0))
    model = spec.compile()
    return float(model.body_subtreemass[1])  # the builder's one top-level body


def _density(builder: Callable[..., None], mass: float | None) -> float:
    """The density (kg/m^3) of every geom of ``builder`` that gives it ``mass`` kg (None: 500, the rig's own)."""
    return 500.0 if mass is None else 500.0 * (mass / nominal_mass(builder))


def table(spec: mujoco.MjSpec, size_xy: tuple[float, float], top: float) -> None:
    """A static table centred under the origin with its top at height ``top``."""
    body = spec.worldbody.add_body(name="table", pos=[0, 0, top / 2])
    _geom(body, name="table", type=G.mjGEOM_BOX, size=[size_xy[0] / 2, size_xy[1] / 2, top / 2],
          rgba=[0.55, 0.42, 0.3, 1], friction=[1, 0.005, 0.0001])


def bucket(spec: mujoco.MjSpec, pos: tuple[float, float, float], *, segments: int = 16) -> None:
    """An open truncated cone (bottom radius 2.8 cm, top 5.5 cm, height 9.75 cm, 4 mm wall) on a free joint.

    The body origin is at mid-height, like the PartNet bucket's.
    """
    h, r0, r1, wall = 0.0975, 0.028, 0.055, 0.004
    body = spec.worldbody.add_body(name="bucket", pos=list(pos))
    body.add_freejoint(name="bucket_free")
    rgba = [0.2, 0.45, 0.8, 1]
    _geom(body, name="bucket_bottom", type=G.mjGEOM_CYLINDER, size=[r0, wall / 2, 0], pos=[0, 0, -h / 2 + wall / 2],
          rgba=rgba, density=500)
    tilt = math.atan2(r1 - r0, h)
    slant = math.hypot(r1 - r0, h)
    rmid = (r0 + r1) / 2
    half_w = math.pi * (r1 + r0) / segments / 2 * 1.05
    for i in range(segments):
        a = 2 * math.pi * i / segments
        c, s = math.cos(a), math.sin(a)
        # rotate a box standing on z about the tangent so that it leans outwards, then about z to angle a
        q_tilt = np.zeros(4)
        mujoco.mju_axisAngle2Quat(q_tilt, np.array([0.0, 1.0, 0.0]), tilt)
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, np.array(_yaw_quat(a)), q_tilt)
        _geom(body, name=f"bucket_wall{i}", type=G.mjGEOM_BOX, size=[wall / 2, half_w, slant / 2],
              pos=[rmid * c, rmid * s, 0], quat=q.tolist(), rgba=rgba, density=500)
    body.add_site(name="bucket_center", pos=[0, 0, 0], size=[0.005] * 3, group=3)


def cube(spec: mujoco.MjSpec, pos: tuple[float, float, float], *, half: float = 0.025) -> None:
    """The 5 cm multicolour cube (density 567) on a free joint."""
    body = spec.worldbody.add_body(name="cube", pos=list(pos))
    body.add_freejoint(name="cube_free")
    _geom(body, name="cube", type=G.mjGEOM_BOX, size=[half] * 3, rgba=[0.9, 0.3, 0.2, 1], density=567, condim=4)
    body.add_site(name="cube_center", pos=[0, 0, 0], size=[0.005] * 3, group=3)


def scissors(spec: mujoco.MjSpec, pos: tuple[float, float, float], *, closed: float = -0.59,
             mass: float | None = None, hinge_damping: float = 0.02) -> None:
    """Two-part scissors lying flat: a free fixed half and a moving half on a vertical hinge at the pivot.

    Blades point to -x, handles to +x (towards the hands). The hinge ``scissors_hinge`` has the reference
    limits [-0.597, 0.4] rad and reads ``closed`` (-0.59) when the halves are aligned; opening increases it.
    Handle sites: ``scissors_handle_right`` (moving half) and ``scissors_handle_left`` (fixed half).
    ``mass``: total kg, spread by volume (None: density 500, 0.114 kg); ``hinge_damping`` in N m s/rad.
    """
    density = _density(scissors, mass)
    blade = [0.13, 0.012, 0.0025]
    ring = [0.055, 0.03, 0.006]
    body = spec.worldbody.add_body(name="scissors", pos=list(pos))
    body.add_freejoint(name="scissors_free")
    grey, red = [0.7, 0.72, 0.75, 1], [0.85, 0.2, 0.2, 1]
    _geom(body, name="scissors_blade_fixed", type=G.mjGEOM_BOX, size=blade, pos=[-0.13, -0.01, -0.0035],
          rgba=grey, density=density)
    _geom(body, name="scissors_ring_fixed", type=G.mjGEOM_BOX, size=ring, pos=[0.11, -0.045, 0], rgba=red,
          density=density)
    _geom(body, name="scissors_screw", type=G.mjGEOM_CYLINDER, size=[0.012, 0.008, 0], pos=[0, 0, 0], rgba=grey,
          density=density)
    body.add_site(name="scissors_handle_left", pos=[0.11, -0.045, 0.0], size=[0.005] * 3, group=3)
    moving = body.add_body(name="scissors_moving", pos=[0, 0, 0])
    moving.add_joint(name="scissors_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], ref=closed,
                     range=[-0.597, 0.4], limited=mujoco.mjtLimited.mjLIMITED_TRUE, damping=hinge_damping)
    _geom(moving, name="scissors_blade_moving", type=G.mjGEOM_BOX, size=blade, pos=[-0.13, 0.01, 0.0035],
          rgba=grey, density=density)
    _geom(moving, name="scissors_ring_moving", type=G.mjGEOM_BOX, size=ring, pos=[0.11, 0.045, 0], rgba=red,
          density=density)
    moving.add_site(name="scissors_handle_right", pos=[0.11, 0.045, 0.0], size=[0.005] * 3, group=3)


#: Bi-DexHands' scissors (PartNet-Mobility 10495 at scale 0.3) as boxes fitted to its six convex hulls (each
#: within about 1 cm, top view), in the frame of the pivot with x towards the hands, as (name, pos, yaw in
#: degrees, half sizes); the moving half's at its hinge angle 0, where the URDF models the halves 34 degrees
#: open. Measured from the OBJ vertices through the URDF chain (docs/simulator.md, the scissors table).
REFERENCE_SCISSORS_FIXED = (
    ("blade_fixed", (-0.0820, 0.0202, -0.00252), -15.11, (0.1464, 0.0144, 0.00266)),
    ("ring_fixed", (0.1825, -0.0872, -0.00184), -6.71, (0.0565, 0.0366, 0.00594)),
    ("shank_fixed", (0.0912, -0.0540, -0.00184), -27.42, (0.0580, 0.0254, 0.00594)),
)
REFERENCE_SCISSORS_MOVING = (
    ("blade_moving", (-0.0783, -0.0232, 0.00279), 21.42, (0.1517, 0.0160, 0.00265)),
    ("ring_moving", (0.1812, 0.1059, 0.00204), 13.93, (0.0589, 0.0352, 0.00594)),
    ("shank_moving", (0.0922, 0.0633, 0.00204), 30.19, (0.0572, 0.0240, 0.00594)),
)
#: The reference's reward points (``link_0`` + 0.2 x - 0.1 z, ``link_1`` + 0.15 x + 0.1 z) in the same frames.
REFERENCE_SCISSORS_HANDLES = {"right": (0.2, 0.1, 0.0), "left": (0.2198, -0.0966, 0.0)}
REFERENCE_SCISSORS_LOWEST = 0.00778  # the fixed handle's underside below the pivot plane


def scissors_reference(spec: mujoco.MjSpec, pivot: tuple[float, float, float], *, closed: float = -0.59,
                       mass: float | None = None, hinge_damping: float = 0.02) -> None:
    """Bi-DexHands' scissors: 0.51 m long, handle rings about 0.22 x 0.12 m, from `REFERENCE_SCISSORS_FIXED`.

    Same names and conventions as `scissors` (body ``scissors`` with the free joint at the pivot ``pivot``,
    hinge ``scissors_hinge`` about +z reading ``closed`` when closed, sites ``scissors_handle_right`` /
    ``scissors_handle_left`` at the reference's reward points). ``mass``: total kg, spread by volume (None:
    density 500, 0.214 kg; the reference's hulls at density 500: 0.208).
    """
    screw = (0.0063, 0.0053)  # radius, half height
    density = _density(scissors_reference, mass)
    grey, red = [0.7, 0.72, 0.75, 1], [0.85, 0.2, 0.2, 1]
    body = spec.worldbody.add_body(name="scissors", pos=list(pivot))
    body.add_freejoint(name="scissors_free")
    moving = body.add_body(name="scissors_moving", pos=[0, 0, 0], quat=_yaw_quat(closed))
    moving.add_joint(name="scissors_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], ref=closed,
                     range=[-0.5969, 0.4], limited=mujoco.mjtLimited.mjLIMITED_TRUE, damping=hinge_damping)
    for parent, parts in ((body, REFERENCE_SCISSORS_FIXED), (moving, REFERENCE_SCISSORS_MOVING)):
        for name, pos, yaw, half in parts:
            _geom(parent, name=f"scissors_{name}", type=G.mjGEOM_BOX, size=list(half), pos=list(pos),
                  quat=_yaw_quat(math.radians(yaw)), rgba=grey if name.startswith("blade") else red,
                  density=density)
    _geom(body, name="scissors_screw", type=G.mjGEOM_CYLINDER, size=[screw[0], screw[1], 0], pos=[0, 0, 0.0001],
          rgba=grey, density=density)
    for hand, parent in (("right", moving), ("left", body)):
        parent.add_site(name=f"scissors_handle_{hand}", pos=list(REFERENCE_SCISSORS_HANDLES[hand]), size=[0.005] * 3,
                        group=3)


def door(spec: mujoco.MjSpec, *, opens_towards: float = 1.0, bottom: float = 0.15, handle_height: float = 0.6,
         density: float = 300.0, friction: tuple[float, float] = (0.1, HAND_FRICTION), stiffness: float = 0.0,
         spring_target: float = math.pi / 2) -> None:
    """A fixed double door in the plane x = 0: two 0.44 x 0.925 x 0.018 m leaves hinged at y = +-0.44.

    ``opens_towards`` = +1 swings the leaves towards +x (the hands' side: closing inward is a push), -1 away
    (closing outward is a pull). Hinges ``door_hinge_right`` / ``door_hinge_left`` have limits [0, pi/2], 0 =
    closed, damping 1 N m s/rad, and a spring of ``stiffness`` N m/rad towards ``spring_target`` rad. Handle
    bars sit on the hands' face (+x when closed) near the meeting edge, centred at world height
    ``handle_height``, with sites ``door_handle_right`` / ``door_handle_left`` 0.39 m from the hinge and 0.04 m
    off the leaf. ``bottom``: world height of the leaves' lower edge; ``density`` (kg/m^3) of leaves and bars;
    ``friction``: sliding friction of (the panels, everything else).
    """
    w, hgt, t = 0.44, 0.925, 0.018
    frame = spec.worldbody.add_body(name="door", pos=[0, 0, bottom])
    wood, metal = [0.75, 0.6, 0.45, 1], [0.3, 0.3, 0.32, 1]
    panel_mu, other_mu = [friction[0], 0.005, 0.0001], [friction[1], 0.005, 0.0001]
    for side in (1, -1):
        _geom(frame, name=f"door_rail_{'top' if side > 0 else 'bottom'}", type=G.mjGEOM_BOX,
              size=[0.024, 0.88, 0.002], pos=[0, 0, hgt + 0.004 if side > 0 else -0.004], rgba=metal,
              friction=other_mu)
    bar_z = handle_height - bottom
    for hand, ys in (("right", 1.0), ("left", -1.0)):
        leaf = frame.add_body(name=f"door_leaf_{hand}", pos=[0, ys * w, 0])
        leaf.add_joint(name=f"door_hinge_{hand}", type=mujoco.mjtJoint.mjJNT_HINGE,
                       axis=[0, 0, ys * opens_towards], range=[0, math.pi / 2],
                       limited=mujoco.mjtLimited.mjLIMITED_TRUE, damping=1.0, stiffness=[stiffness, 0.0, 0.0],
                       springref=spring_target)
        _geom(leaf, name=f"door_panel_{hand}", type=G.mjGEOM_BOX, size=[t / 2, w / 2 - 0.002, hgt / 2],
              pos=[0, -ys * w / 2, hgt / 2], rgba=wood, density=density, friction=panel_mu)
        hy = -ys * 0.39
        _geom(leaf, name=f"door_bar_{hand}", type=G.mjGEOM_CAPSULE, size=[0.012, 0.15, 0],
              pos=[0.04, hy, bar_z], rgba=metal, density=density, friction=other_mu)
        for dz in (-0.13, 0.13):
            _geom(leaf, name=f"door_bar_{hand}_post{'a' if dz < 0 else 'b'}", type=G.mjGEOM_BOX,
                  size=[0.02, 0.008, 0.008], pos=[0.02, hy, bar_z + dz], rgba=metal, density=density,
                  friction=other_mu)
        leaf.add_site(name=f"door_handle_{hand}", pos=[0.04, hy, bar_z], size=[0.005] * 3, group=3)


def cup(spec: mujoco.MjSpec, pos: tuple[float, float, float], *, mass: float | None = None) -> None:
    """A mug (radius ~4.5 cm, height 12.3 cm, solid like its convex hull) with two handle loops on +-y.

    The body origin is at the bottom centre. Handle sites ``cup_handle_right`` (+y) / ``cup_handle_left`` (-y)
    sit at the loops' centres, 6.2 cm from the axis. ``mass``: total kg, spread by volume (None: density 500,
    0.464 kg).
    """
    density = _density(cup, mass)
    r, h = 0.045, 0.123
    body = spec.worldbody.add_body(name="cup", pos=list(pos))
    body.add_freejoint(name="cup_free")
    white = [0.92, 0.92, 0.88, 1]
    _geom(body, name="cup_body", type=G.mjGEOM_CYLINDER, size=[r, h / 2, 0], pos=[0, 0, h / 2], rgba=white,
          density=density, friction=[0.5, 0.005, 0.0001])
    _geom(body, name="cup_rim", type=G.mjGEOM_CYLINDER, size=[r + 0.004, 0.006, 0], pos=[0, 0, h - 0.006],
          rgba=[0.3, 0.5, 0.8, 1], density=density)
    for hand, ys in (("right", 1.0), ("left", -1.0)):
        c = 0.075
        blue = [0.3, 0.5, 0.8, 1]
        _geom(body, name=f"cup_handle_{hand}_outer", type=G.mjGEOM_BOX, size=[0.008, 0.006, 0.035],
              pos=[0, ys * (c + 0.015), h / 2], rgba=blue, density=density)
        for dz in (-0.03, 0.03):
            _geom(body, name=f"cup_handle_{hand}_{'lo' if dz < 0 else 'hi'}", type=G.mjGEOM_BOX,
                  size=[0.008, 0.018, 0.006], pos=[0, ys * (r + 0.016), h / 2 + dz], rgba=blue, density=density)
        body.add_site(name=f"cup_handle_{hand}", pos=[0, ys * 0.062, h / 2], size=[0.005] * 3, group=3)
