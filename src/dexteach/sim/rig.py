"""The two-hand rig: two Shadow hands on floating, gravity-free, damped bases, composed with ``mujoco.MjSpec``.

Each hand is the gymnasium-robotics right-hand model attached with a prefix (``rh/``, ``lh/``); the left hand
is a second copy of the right-hand model, exactly as Bi-DexHands does. The hand-mount body gets three world
slides and a ball joint at the hand's centre of mass, damped at a rate (1/s): joint damping = rate x mass for
the slides and rate x mean rotational inertia for the ball. The rig's own rate is 100 1/s, Isaac Gym's
``linear_damping = angular_damping = 100`` taken as MuJoCo's implicit damper; PhysX 5 also scales the applied
force down by (1 - 100 h), which `physx_wrench_gain` gives (1/6 at 1/120 s; the task applies it). The base is
moved by a world-frame wrench on the forearm (``xfrc_applied``), the 20 finger and wrist joints by the model's
position actuators.

Collision bits: world and objects 1, right hand 2, left hand 4; each hand collides with the world, the objects
and the other hand, and with itself only through the model's explicit finger pairs.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from dexteach.sim import constants as C
from dexteach.sim.assets import load_hand_spec

MOUNT = C.SOURCE_PREFIX + "hand mount"
FOREARM = C.SOURCE_PREFIX + "forearm"
COLLISION_BITS = {"world": 1, "right": 2, "left": 4}
BASE_DAMPING = 100.0  # 1/s, linear and angular: Isaac Gym's value, applied as MuJoCo's implicit damper


def physx_wrench_gain(rate: float, timestep: float) -> float:
    """The share of an applied force that moves an articulation link PhysX 5 damps at ``rate`` (1/s).

    PhysX 5's articulation solver adds the damping force m c v and scales the link's external force by
    (1 - c h) (``zDamp = m c v - zExt c h``, `physx/source/gpuarticulation/src/CUDA/forwardDynamic2.cu`; the CPU
    solver alike), then solves contacts with the link's own mass. So under a force F the terminal speed is
    (1 - c h) F / (m c) and a hand held still by a contact pushes on it with (1 - c h) F: a sixth of F at
    100 1/s and h = 1/120. MuJoCo's implicit damper at the same rate with the force scaled by this gain gives
    both; its velocity settles within a few substeps instead of PhysX's one.
    """
    return 1.0 - rate * timestep


@dataclass(frozen=True)
class HandPlacement:
    """Where a hand's mount sits and which way it faces, in world coordinates.

    ``fingers``: the direction the extended fingers point (the hand's local +z);
    ``palm``: the direction the palm faces (the hand's local -y).
    """

    pos: tuple[float, float, float]
    fingers: tuple[float, float, float]
    palm: tuple[float, float, float]

    def quat(self) -> np.ndarray:
        """Orientation of the hand mount as a unit quaternion (w, x, y, z)."""
        z = np.asarray(self.fingers, float)
        z /= np.linalg.norm(z)
        y = -np.asarray(self.palm, float)
        y -= z * (y @ z)
        y /= np.linalg.norm(y)
        x = np.cross(y, z)
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, np.stack([x, y, z], axis=1).ravel())
        return q


@dataclass(frozen=True)
class BaseDynamics:
    """Mass properties of one hand about its base joints, measured once on the compiled hand model."""

    mass: float
    com: tuple[float, float, float]  # in the mount frame
    rot_inertia: float  # mean of the ball joint's three diagonal inertias


def _hand_spec(base_joints: bool, com: tuple[float, float, float] = (0.0, 0.0, 0.0),
               axes: np.ndarray | None = None) -> mujoco.MjSpec:
    """One hand with its mount at the origin; ``axes`` (3, 3): the slide axes in the mount frame (rows)."""
    spec = load_hand_spec()
    mount = spec.body(MOUNT)
    mount.pos = [0.0, 0.0, 0.0]
    mount.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    mount.quat = [1.0, 0.0, 0.0, 0.0]
    if base_joints:
        for i, axis in enumerate(np.eye(3) if axes is None else axes):
            mount.add_joint(
                name=f"base_slide_{'xyz'[i]}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis, pos=com,
                limited=mujoco.mjtLimited.mjLIMITED_FALSE,
            )
        mount.add_joint(name="base_ball", type=mujoco.mjtJoint.mjJNT_BALL, pos=com,
                        limited=mujoco.mjtLimited.mjLIMITED_FALSE)
    return spec


@functools.cache
def base_dynamics() -> BaseDynamics:
    """Mass, centre of mass and rotational inertia of one hand in its rest pose (all joints at 0)."""
    m = _hand_spec(False).compile()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    mount = m.body(MOUNT).id
    com = tuple(float(v) for v in d.subtree_com[mount])
    mass = float(m.body_subtreemass[mount])
    m2 = _hand_spec(True, com).compile()
    d2 = mujoco.MjData(m2)
    mujoco.mj_forward(m2, d2)
    full = np.zeros((m2.nv, m2.nv))
    mujoco.mj_fullM(m2, d2, full)
    ball = m2.jnt_dofadr[m2.joint("base_ball").id]
    rot = float(np.mean(np.diag(full)[ball : ball + 3]))
    return BaseDynamics(mass=mass, com=com, rot_inertia=rot)


def new_scene(timestep: float = 1.0 / 120.0, iterations: int = 100, cone: str = "pyramidal") -> mujoco.MjSpec:
    """An empty world with the options, sizes, lights, floor and camera every task shares."""
    spec = mujoco.MjSpec()
    spec.modelname = "dexteach_bimanual"
    spec.compiler.degree = False
    opt = spec.option
    opt.timestep = timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL if cone == "pyramidal" else mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.iterations = iterations
    opt.ls_iterations = max(1, iterations // 2)
    spec.nuser_jnt = spec.nuser_site = spec.nuser_tendon = spec.nuser_sensor = 1
    spec.nuser_actuator = 16
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    spec.visual.quality.shadowsize = 2048
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    world = spec.worldbody
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.25, 0.3, 0.35], rgb2=[0.3, 0.35, 0.4], width=512, height=512)
    spec.add_material(name="floor", textures=["", "grid"], texrepeat=[8, 8])
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.05], material="floor",
                   contype=COLLISION_BITS["world"], conaffinity=COLLISION_BITS["world"])
    world.add_light(name="key", pos=[0.8, 0.0, 2.5], dir=[-0.3, 0.0, -1.0],
                    type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.7, 0.7, 0.7], castshadow=True)
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.55, 0.65, 0.8], rgb2=[0.1, 0.12, 0.15],
                     width=256, height=256)
    return spec


def add_camera(spec: mujoco.MjSpec, name: str, pos: tuple[float, float, float],
               target: tuple[float, float, float]) -> None:
    """A fixed camera at ``pos`` looking at ``target`` (z up in the image)."""
    fwd = np.asarray(target, float) - np.asarray(pos, float)
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    spec.worldbody.add_camera(name=name, pos=list(pos), xyaxes=[*right, *up])


def add_hand(spec: mujoco.MjSpec, hand: str, placement: HandPlacement, *, linear_damping: float = BASE_DAMPING,
             angular_damping: float = BASE_DAMPING, forearm_collision: bool = True) -> None:
    """Attach one hand (``"right"`` or ``"left"``) at ``placement`` with its base joints, sites and sensors."""
    dyn = base_dynamics()
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, placement.quat())
    # slides along world x, y, z: their axes expressed in the mount frame are the rows of R^T... i.e. R's rows
    child = _hand_spec(True, dyn.com, axes=rot.reshape(3, 3))
    child.option.timestep = spec.option.timestep
    child.option.iterations = spec.option.iterations
    child.option.ls_iterations = spec.option.ls_iterations
    child.njmax = child.nconmax = -1
    for i in range(3):
        child.joint(f"base_slide_{'xyz'[i]}").damping = [linear_damping * dyn.mass, 0.0, 0.0]
    child.joint("base_ball").damping = [angular_damping * dyn.rot_inertia, 0.0, 0.0]
    own, other = COLLISION_BITS[hand], COLLISION_BITS["left" if hand == "right" else "right"]
    for body in child.bodies:
        body.gravcomp = 1.0
    for geom in child.geoms:
        if geom.contype or geom.conaffinity:
            geom.contype, geom.conaffinity = own, COLLISION_BITS["world"] | other
        if geom.name == C.SOURCE_PREFIX + "C_forearm" and not forearm_collision:
            geom.contype = geom.conaffinity = 0
    sp = C.SOURCE_PREFIX
    for f in C.FINGERS:
        distal = child.body(f"{sp}{f}distal")
        distal.add_site(name=f"{sp}fingertip_{f}", pos=list(C.FINGERTIP_OFFSET), size=[0.004] * 3, group=3)
        distal.add_site(name=f"{sp}ft_{f}", pos=[0, 0, 0], size=[0.003] * 3, group=3)
    child.body(f"{sp}palm").add_site(name=f"{sp}hand_center", pos=list(C.HAND_CENTER_OFFSET), size=[0.005] * 3,
                                     group=3)
    frame = spec.worldbody.add_frame(pos=list(placement.pos), quat=list(placement.quat()))
    frame.attach_body(child.body(MOUNT), C.PREFIX[hand], "")
    _add_hand_sensors(spec, hand)


def _add_hand_sensors(spec: mujoco.MjSpec, hand: str) -> None:
    site = mujoco.mjtObj.mjOBJ_SITE
    S = mujoco.mjtSensor
    for f in C.FINGERS:
        tip = C.name(hand, f"fingertip_{f}")
        for kind, typ in (("pos", S.mjSENS_FRAMEPOS), ("quat", S.mjSENS_FRAMEQUAT),
                          ("linvel", S.mjSENS_FRAMELINVEL), ("angvel", S.mjSENS_FRAMEANGVEL)):
            spec.add_sensor(name=f"{tip}_{kind}", type=typ, objtype=site, objname=tip)
        ft = C.name(hand, f"ft_{f}")
        spec.add_sensor(name=f"{ft}_force", type=S.mjSENS_FORCE, objtype=site, objname=ft)
        spec.add_sensor(name=f"{ft}_torque", type=S.mjSENS_TORQUE, objtype=site, objname=ft)
    center = C.name(hand, "hand_center")
    spec.add_sensor(name=f"{center}_pos", type=S.mjSENS_FRAMEPOS, objtype=site, objname=center)
    forearm = C.name(hand, "forearm")
    for kind, typ in (("quat", S.mjSENS_FRAMEQUAT), ("xaxis", S.mjSENS_FRAMEXAXIS), ("yaxis", S.mjSENS_FRAMEYAXIS),
                      ("zaxis", S.mjSENS_FRAMEZAXIS)):  # the axes: the hand_euler input
        spec.add_sensor(name=f"{forearm}_{kind}", type=typ, objtype=mujoco.mjtObj.mjOBJ_XBODY, objname=forearm)


def add_body_sensors(spec: mujoco.MjSpec, body: str, *, velocities: bool = True) -> None:
    """Pose (and velocity) sensors of an object body's frame: ``{body}_pos``, ``_quat``, ``_linvel``, ``_angvel``."""
    S = mujoco.mjtSensor
    kinds = [("pos", S.mjSENS_FRAMEPOS), ("quat", S.mjSENS_FRAMEQUAT)]
    if velocities:
        kinds += [("linvel", S.mjSENS_FRAMELINVEL), ("angvel", S.mjSENS_FRAMEANGVEL)]
    for kind, typ in kinds:
        spec.add_sensor(name=f"{body}_{kind}", type=typ, objtype=mujoco.mjtObj.mjOBJ_XBODY, objname=body)


def add_site_pos_sensor(spec: mujoco.MjSpec, site: str) -> None:
    """World position of a site, as sensor ``{site}_pos``."""
    spec.add_sensor(name=f"{site}_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS, objtype=mujoco.mjtObj.mjOBJ_SITE,
                    objname=site)
