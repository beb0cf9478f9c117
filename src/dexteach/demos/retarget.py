"""Retargeting: an OpenXR-26 hand pose -> 20 Shadow joint targets (radians, `SIM_JOINTS` order) + palm pose.

Two retargeters share the `Retargeter` protocol and are vectorised over frames (joints (T, 26, 3)):

**ThesisRetargeter** (Table A.1 of the thesis). ``cal_angle(a, b, c)`` (eq A.1) is the interior angle at b,
``arccos`` of the clipped cosine, in [0, pi] (pi = straight). Thesis Leap names -> OpenXR joints (each Leap name is
the *start* joint of that bone; Leap's zero-length thumb metacarpal shifts the thumb by one):

====================================  ===========================================
thesis name                           OpenXR joint
====================================  ===========================================
<f>_metacarpal / _proximal /          <F>_METACARPAL / _PROXIMAL (MCP) /
_intermediate / _distal (f = index,   _INTERMEDIATE (PIP) / _DISTAL (DIP);
middle, ring, pinky)                  pinky -> LITTLE
thumb_proximal / _intermediate /      THUMB_METACARPAL (CMC) / THUMB_PROXIMAL (MCP) /
_distal / _tip                        THUMB_DISTAL (IP) / THUMB_TIP
palm_pos, palm_normal                 palm position; palm normal = -Y of the palm quaternion (volar)
palm_rot                              rotation vector of q_neutral^-1 * q_palm in the neutral palm frame,
                                      reordered (about normal, about lateral, about distal); the first
                                      entry is Leap's yaw: about the palm normal (-Y), + = fingers to the right
====================================  ===========================================

``palm_normal`` is a direction, so in the THJ4 / LFJ4 rows it is used as the vector ``c - b`` itself.

*Sign interpretation* (``convention="bend"``, the default). Literally, ``cal_angle - pi`` lies in [-pi, 0]: the
finger J1/J2 rows (range [0, 1.571]) would clip to 0 for every pose, and the ``+ c`` rows (MFJ3, RFJ3, LFJ3, THJ4,
LFJ4) would sit at their upper bound for every pose. We read every row as ``±(theta - c)`` and pick the sign so that
the motion matches the MJCF's positive direction (checked on the model: + finger J1/J2 = flexion, + J3 = radial,
+ LFJ4 = cupping, + THJ4 = opposition, - THJ0/THJ1 = flexion):

- finger J1/J2: ``pi - theta`` (the bend angle); THJ0/THJ1: ``theta - pi`` as written (negative = flexion);
- FFJ3: ``theta - 1.71`` as written (its reference, the middle MCP, is on the ulnar side);
- MFJ3 / RFJ3 / LFJ3 / THJ4 / LFJ4: ``c - theta`` (reference on the radial side / the palm normal);
- THJ2 = 0, THJ3 = 1.1, WRJ0 = -1.5 palm_rot[1], WRJ1 = -0.5 palm_rot[0] - 0.5 as written, with palm_rot[0] the
  Leap yaw the thesis cites (positive when the hand points to the right). For a right hand a radial turn (fingers
  to the left, towards the thumb) then raises WRJ1 towards its radial bound 0.14. Both sim hands are right-hand
  models (as in the reference), so the same formula turns the sim's left hand the same way in the world.

``convention="literal"`` evaluates the table exactly as printed (for comparison), with palm_rot[0] taken about
the back of the hand (+Y), which deviates the wrist opposite to the human's. Both clip to the table ranges.

**SignedRetargeter**: signed angles about each joint's axis, no arccos. Palm frame from the joints (distal =
wrist -> middle MCP, volar normal from the index-ring MCP line, chirality-aware). Per finger: abduction J3 = the
in-palm-plane angle of the finger (a fit over all its bones) from its metacarpal, + radial; flexion = ``atan2``
of each bone's volar vs in-plane component, differenced along the chain. Thumb: flexion ``atan2`` about
``normalize(m x n)``; THJ4 = ``1.1 - angle(metacarpal, normal)`` via atan2; LFJ4 from the little metacarpal's
elevation (see `dexteach.demos.skeleton` for the exact conventions). Wrist joints are 0 by default: the base PD
already follows the palm orientation (``wrist="thesis"`` uses the table rows instead). Unbiased at a straight
finger under keypoint noise (the thesis angle is not: it cannot go below 0).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from dexteach.demos.hand import HandPose, J
from dexteach.demos.joints import JOINT_INDEX, JOINT_RANGES, SIM_JOINTS
from dexteach.demos.quat import normalize, quat_conj, quat_mul, quat_to_matrix, quat_to_rotvec
from dexteach.demos.skeleton import LF_CUP_GAMMA, NEUTRAL_PALM_QUAT
from dexteach.errors import DexteachError, check_choice


@runtime_checkable
class Retargeter(Protocol):
    """Maps hand joints to Shadow joint targets; ``batch`` is the vectorised core."""

    name: str

    def batch(self, joints: np.ndarray, palm: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Joints (T, 26, 3), palm (T, 7) -> targets (T, 20) rad, palm target (T, 7)."""
        ...

    def __call__(self, pose: HandPose) -> tuple[np.ndarray, np.ndarray]:
        """One pose -> targets (20,), palm target (7,)."""
        ...


def cal_angle(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Eq A.1: the angle at ``b`` between b->a and b->c, ``arccos`` of the cosine clipped into [-1, 1]."""
    return vec_angle(np.asarray(a) - b, np.asarray(c) - b)


def vec_angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unsigned angle between vectors (..., 3) in [0, pi] via arccos (clipped), as the thesis computes it."""
    cos = np.sum(u * v, -1) / np.maximum(np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1), 1e-12)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def _check(joints: np.ndarray, palm: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
    check_choice("hand side", side, ("right", "left"))
    joints, palm = np.asarray(joints, float), np.asarray(palm, float)
    if joints.ndim != 3 or joints.shape[1:] != (26, 3) or palm.shape != (joints.shape[0], 7):
        raise DexteachError(f"retarget needs joints (T,26,3) and palm (T,7), got {joints.shape} and {palm.shape}")
    return joints, palm


def palm_rot(palm_quat: np.ndarray, neutral: np.ndarray = NEUTRAL_PALM_QUAT, leap_yaw: bool = True) -> np.ndarray:
    """Thesis ``palm_rot``: (about normal, about lateral, about distal) of q_neutral^-1 q, (..., 3) rad.

    ``leap_yaw``: the first entry is about the palm normal (-Y, volar), so it is positive when the fingers turn to
    the right (Leap's yaw); False takes it about +Y (the back of the hand), the old literal reading.
    """
    rv = quat_to_rotvec(quat_mul(quat_conj(neutral), palm_quat))  # in the neutral palm-local frame (X, Y, Z)
    out = rv[..., [1, 0, 2]]
    if leap_yaw:
        out[..., 0] = -out[..., 0]
    return out


class _Base:
    name = "base"

    def __init__(self, neutral_palm_quat=NEUTRAL_PALM_QUAT, palm_offset=(0.0, 0.0, 0.0)):
        self.neutral = np.asarray(neutral_palm_quat, float)  # palm orientation that reads as zero wrist angles
        self.palm_offset = np.asarray(palm_offset, float)

    def __call__(self, pose: HandPose) -> tuple[np.ndarray, np.ndarray]:
        t, p = self.batch(pose.joints[None], pose.palm[None], pose.side)
        return t[0], p[0]

    def _palm_target(self, palm: np.ndarray) -> np.ndarray:
        out = palm.copy()  # "the coordinates and orientations of the palms remain unchanged" (+ a fixed offset)
        out[:, :3] += self.palm_offset
        return out

    @staticmethod
    def _clip(out: np.ndarray) -> np.ndarray:
        return np.clip(out, JOINT_RANGES[:, 0], JOINT_RANGES[:, 1])


_FLEX = {"FF": "INDEX", "MF": "MIDDLE", "RF": "RING", "LF": "LITTLE"}
# abduction rows: (finger, reference MCP, offset, sign in the bend reading)
_ABD = {"FFJ3": ("INDEX", "MIDDLE", -1.71, 1.0), "MFJ3": ("MIDDLE", "INDEX", 1.57, -1.0),
        "RFJ3": ("RING", "MIDDLE", 1.3, -1.0), "LFJ3": ("LITTLE", "MIDDLE", 1.3, -1.0)}


class ThesisRetargeter(_Base):
    """Table A.1 of the thesis (eq A.1 angles + offsets + fixed THJ2/THJ3, clipped); see the module docstring."""

    name = "thesis"

    def __init__(self, convention: str = "bend", neutral_palm_quat=NEUTRAL_PALM_QUAT, palm_offset=(0.0, 0.0, 0.0)):
        super().__init__(neutral_palm_quat, palm_offset)
        check_choice("thesis convention", convention, ("bend", "literal"))
        self.convention = convention
        self.name = f"thesis-{convention}"

    def batch(self, joints: np.ndarray, palm: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Table A.1 on (T, 26, 3) joints -> (T, 20) targets, (T, 7) palm target."""
        joints, palm = _check(joints, palm, side)
        x = {name: joints[:, i] for name, i in J.items()}
        lit = self.convention == "literal"
        normal = -quat_to_matrix(palm[:, 3:])[..., :, 1]  # palm_normal: volar = -Y
        out = np.zeros((joints.shape[0], len(SIM_JOINTS)))

        def put(name, value):
            out[:, JOINT_INDEX[name]] = value

        for pre, f in _FLEX.items():
            j1 = cal_angle(x[f"{f}_DISTAL"], x[f"{f}_INTERMEDIATE"], x[f"{f}_PROXIMAL"])
            j2 = cal_angle(x[f"{f}_INTERMEDIATE"], x[f"{f}_PROXIMAL"], x[f"{f}_METACARPAL"])
            put(f"{pre}J1", j1 - np.pi if lit else np.pi - j1)
            put(f"{pre}J2", j2 - np.pi if lit else np.pi - j2)
        for name, (f, ref, c, sign) in _ABD.items():
            th = cal_angle(x[f"{f}_INTERMEDIATE"], x[f"{f}_PROXIMAL"], x[f"{ref}_PROXIMAL"])
            put(name, th + c if (lit or sign > 0) else c - th)
        th0 = cal_angle(x["THUMB_TIP"], x["THUMB_DISTAL"], x["THUMB_PROXIMAL"])
        th1 = cal_angle(x["THUMB_DISTAL"], x["THUMB_PROXIMAL"], x["THUMB_METACARPAL"])
        th4 = vec_angle(x["THUMB_PROXIMAL"] - x["THUMB_METACARPAL"], normal)
        lf4 = vec_angle(x["LITTLE_PROXIMAL"] - palm[:, :3], normal)
        put("THJ0", th0 - np.pi)
        put("THJ1", th1 - np.pi)
        put("THJ2", 0.0)
        put("THJ3", 1.1)
        put("THJ4", th4 + 1.1 if lit else 1.1 - th4)
        put("LFJ4", lf4 + 1.0 if lit else 1.0 - lf4)
        rot = palm_rot(palm[:, 3:], self.neutral, leap_yaw=not lit)
        put("WRJ0", -rot[:, 1] * 1.5)
        put("WRJ1", -rot[:, 0] * 0.5 - 0.5)
        return self._clip(out), self._palm_target(palm)


def palm_frame(joints: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Orthonormal (distal, radial, volar) axes (T, 3) each, from wrist and MCP positions (T, 26, 3)."""
    s = 1.0 if side == "right" else -1.0
    d = normalize(joints[:, J["MIDDLE_PROXIMAL"]] - joints[:, J["WRIST"]])
    across = joints[:, J["INDEX_PROXIMAL"]] - joints[:, J["RING_PROXIMAL"]]
    n = s * normalize(np.cross(across, d))
    d = normalize(d - np.sum(d * n, -1, keepdims=True) * n)
    r = s * np.cross(d, n)
    return d, r, n


def _dot(a, b):
    return np.sum(a * b, -1)


class SignedRetargeter(_Base):
    """Signed joint angles about each joint's axis (atan2, no arccos bias); see the module docstring."""

    name = "signed"

    def __init__(self, wrist: str = "zero", neutral_palm_quat=NEUTRAL_PALM_QUAT, palm_offset=(0.0, 0.0, 0.0)):
        super().__init__(neutral_palm_quat, palm_offset)
        check_choice("wrist mode", wrist, ("zero", "thesis"))
        self.wrist = wrist

    def batch(self, joints: np.ndarray, palm: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Signed angles on (T, 26, 3) joints -> (T, 20) targets, (T, 7) palm target."""
        joints, palm = _check(joints, palm, side)
        s = 1.0 if side == "right" else -1.0
        _, _, n = palm_frame(joints, side)
        out = np.zeros((joints.shape[0], len(SIM_JOINTS)))
        for pre, f in _FLEX.items():
            i = J[f"{f}_METACARPAL"]
            base, mcp, pip, dip, tip = (joints[:, i + k] for k in range(5))
            m = mcp - base
            m_in = normalize(m - _dot(m, n)[:, None] * n)
            r_m = s * np.cross(m_in, n)
            bones = np.stack([pip - mcp, dip - pip, tip - dip], 1)  # (T, 3, 3)
            bx, by = np.einsum("tkc,tc->tk", bones, m_in), np.einsum("tkc,tc->tk", bones, r_m)
            psi = 0.5 * np.arctan2(2 * np.sum(bx * by, 1), np.sum(bx * bx - by * by, 1))  # in-plane finger dir
            p0 = np.cos(psi)[:, None] * m_in + np.sin(psi)[:, None] * r_m
            phi = np.arctan2(np.einsum("tkc,tc->tk", bones, n), np.einsum("tkc,tc->tk", bones, p0))
            phi_meta = np.arctan2(_dot(m, n), _dot(m, m_in))
            out[:, JOINT_INDEX[f"{pre}J3"]] = psi
            out[:, JOINT_INDEX[f"{pre}J2"]] = _wrap(phi[:, 0] - phi_meta)
            out[:, JOINT_INDEX[f"{pre}J1"]] = _wrap(phi[:, 1] - phi[:, 0])
            if pre == "LF":  # cupping from the metacarpal's elevation toward the palm
                elev = _dot(normalize(m), n)
                out[:, JOINT_INDEX["LFJ4"]] = np.arcsin(np.clip(elev / np.sin(LF_CUP_GAMMA), -1.0, 1.0))
        cmc, mcp, ip, tip = (joints[:, J[k]] for k in ("THUMB_METACARPAL", "THUMB_PROXIMAL", "THUMB_DISTAL",
                                                      "THUMB_TIP"))
        mt, pt, qt = mcp - cmc, ip - mcp, tip - ip
        ax = normalize(np.cross(mt, n))
        out[:, JOINT_INDEX["THJ1"]] = -_signed(mt, pt, ax)
        out[:, JOINT_INDEX["THJ0"]] = -_signed(pt, qt, ax)
        out[:, JOINT_INDEX["THJ4"]] = 1.1 - np.arctan2(np.linalg.norm(np.cross(mt, n), axis=-1), _dot(mt, n))
        out[:, JOINT_INDEX["THJ3"]] = 1.1
        if self.wrist == "thesis":
            rot = palm_rot(palm[:, 3:], self.neutral)
            out[:, JOINT_INDEX["WRJ0"]] = -rot[:, 1] * 1.5
            out[:, JOINT_INDEX["WRJ1"]] = -rot[:, 0] * 0.5 - 0.5
        return self._clip(out), self._palm_target(palm)


def _signed(u: np.ndarray, v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Signed angle from u to v about ``axis`` (T, 3): atan2((u x v).axis, u.v)."""
    return np.arctan2(_dot(np.cross(u, v), axis), _dot(u, v))


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


RETARGETERS = {"thesis": ThesisRetargeter, "signed": SignedRetargeter}


def make_retargeter(name: str, **kwargs) -> Retargeter:
    """``"thesis"`` (Table A.1, bend reading), ``"thesis-literal"`` or ``"signed"``."""
    if name == "thesis-literal":
        return ThesisRetargeter(convention="literal", **kwargs)
    check_choice("retargeter", name, [*RETARGETERS, "thesis-literal"])
    return RETARGETERS[name](**kwargs)


def retarget_frame(retargeter: Retargeter, frame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Both hands of a `HandFrame` -> targets (2, 20), palm targets (2, 7), present (2,) bool (right first).

    A missing hand gives NaN rows and present False: the caller holds its previous command.
    """
    targets, palms, present = np.full((2, len(SIM_JOINTS)), np.nan), np.full((2, 7), np.nan), np.zeros(2, bool)
    for h, pose in enumerate((frame.right, frame.left)):
        if pose is not None:
            targets[h], palms[h] = retargeter(pose)
            present[h] = True
    return targets, palms, present
