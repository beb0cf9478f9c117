"""Forward kinematics of a canonical human hand skeleton in OpenXR-26 layout, from Shadow joint angles.

Used by the retargeter tests (build a skeleton from known angles, retarget, compare), by `ScriptedSource`
for synthetic teachers, and for calibration. Geometry is built for a right hand in anatomical coordinates
(r = radial, d = distal, v = volar, right-handed), then mapped to the OpenXR palm-local frame
(X = -s*r, Y = -v, Z = -d with s = +1 right / -1 left: the left hand is the mirror image), then rotated by the
palm quaternion and translated to the palm position.

Angle conventions (the same ones `SignedRetargeter` measures; Shadow/MJCF signs):

- finger J3: abduction of the proximal bone from its metacarpal in the palm plane, + = radial (toward thumb);
- finger J2 / J1: MCP / PIP flexion, + = toward the palm; the DIP bends ``dip_ratio * J1`` (the sim couples it);
- LFJ4: rotation of the little metacarpal (and finger) about an in-palm axis 55.9 deg radial of it (as in the
  MJCF), + = cupping toward the palm;
- THJ4: opposition; the thumb metacarpal leaves the palm plane by ``THJ4 + (pi/2 - 1.1)`` toward the palm, i.e.
  its angle to the palm normal is ``1.1 - THJ4`` (Table A.1 row in the bend reading);
- THJ1 / THJ0: thumb MCP / IP flexion, negative = flexion (as the MJCF ranges); THJ3 / THJ2 do not move it.
"""

from __future__ import annotations

import numpy as np

from dexteach.demos.hand import NUM_JOINTS, J
from dexteach.demos.joints import JOINT_INDEX, SIM_JOINTS
from dexteach.demos.quat import axis_angle_matrix, matrix_to_quat, normalize, quat_to_matrix

# palm down, fingers forward (+x), back of the hand up (+z), in our tracking frame
NEUTRAL_PALM_QUAT = matrix_to_quat(np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
LF_CUP_GAMMA = 0.9755  # angle between the little metacarpal and the LFJ4 axis in the MJCF (55.9 deg)
THUMB_OPPOSITION_OFFSET = np.pi / 2 - 1.1

# canonical right hand, metres, (r, d, v) relative to the wrist
_META = {"INDEX": (0.010, 0.010), "MIDDLE": (0.0, 0.010), "RING": (-0.008, 0.010), "LITTLE": (-0.015, 0.012)}
_MCP = {"INDEX": (0.022, 0.087), "MIDDLE": (0.0, 0.090), "RING": (-0.020, 0.085), "LITTLE": (-0.038, 0.076)}
_LEN = {"INDEX": (0.040, 0.024, 0.020), "MIDDLE": (0.044, 0.028, 0.021), "RING": (0.041, 0.027, 0.020),
        "LITTLE": (0.032, 0.020, 0.018)}
_PREFIX = {"INDEX": "FF", "MIDDLE": "MF", "RING": "RF", "LITTLE": "LF"}
_THUMB_CMC = np.array([0.022, 0.025, 0.012])
_THUMB_LEN = (0.045, 0.032, 0.028)
_PALM = np.array([0.0, 0.045, 0.0])  # midpoint of wrist and middle MCP
_V = np.array([0.0, 0.0, 1.0])


def angles_to_array(angles: dict[str, float] | np.ndarray) -> np.ndarray:
    """A dict of joint name -> radians (missing = 0) or an array (..., 20) -> array (..., 20)."""
    if isinstance(angles, dict):
        out = np.zeros(len(SIM_JOINTS))
        for k, v in angles.items():
            out[JOINT_INDEX[k]] = v
        return out
    return np.asarray(angles, dtype=float)


def _rot_about(axis: np.ndarray, angle: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.einsum("...ij,...j->...i", axis_angle_matrix(axis, angle), x)


def build_skeleton(angles: dict[str, float] | np.ndarray, side: str = "right", palm_pos=(0.0, 0.0, 0.0),
                   palm_quat=None, dip_ratio: float = 0.7) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions (..., 26, 3) and palm pose (..., 7) for Shadow joint angles (..., 20) (see module doc)."""
    a = angles_to_array(angles)
    batch = a.shape[:-1]
    g = {n: a[..., JOINT_INDEX[n]] for n in SIM_JOINTS}
    pts = np.zeros((*batch, NUM_JOINTS, 3))
    pts[..., J["PALM"], :] = _PALM
    for f, pre in _PREFIX.items():
        base = np.array([*_META[f], 0.0])
        mcp = np.array([*_MCP[f], 0.0])
        m = normalize(mcp - base)
        r_m = np.cross(m, _V)
        ab = g[f"{pre}J3"][..., None]
        p0 = np.cos(ab) * m + np.sin(ab) * r_m
        phi = np.zeros(batch)
        x = np.broadcast_to(mcp, (*batch, 3)).copy()
        chain = [x]
        for length, dphi in zip(_LEN[f], (g[f"{pre}J2"], g[f"{pre}J1"], dip_ratio * g[f"{pre}J1"]), strict=True):
            phi = phi + dphi
            x = x + length * (np.cos(phi)[..., None] * p0 + np.sin(phi)[..., None] * _V)
            chain.append(x)
        chain = np.stack(chain, axis=-2)  # (..., 4, 3): MCP, PIP, DIP, TIP
        if f == "LITTLE":  # cupping: rotate the metacarpal + finger about the LFJ4 axis through the base
            axis = np.cos(LF_CUP_GAMMA) * m + np.sin(LF_CUP_GAMMA) * r_m
            chain = base + _rot_about(axis, g["LFJ4"][..., None], chain - base)
        i0 = J[f"{f}_METACARPAL"]
        pts[..., i0, :] = base
        pts[..., i0 + 1:i0 + 5, :] = chain
    # thumb
    omega = (g["THJ4"] + THUMB_OPPOSITION_OFFSET)[..., None]
    b = normalize(np.array([1.0, 1.0, 0.0]))
    mt = np.cos(omega) * b + np.sin(omega) * _V
    ax = normalize(np.cross(mt, _V))
    x = np.broadcast_to(_THUMB_CMC, (*batch, 3)).copy()
    pts[..., J["THUMB_METACARPAL"], :] = x
    x = x + _THUMB_LEN[0] * mt
    pts[..., J["THUMB_PROXIMAL"], :] = x
    beta = np.zeros(batch)
    for k, (length, db) in enumerate(zip(_THUMB_LEN[1:], (-g["THJ1"], -g["THJ0"]), strict=True)):
        beta = beta + db
        x = x + length * _rot_about(ax, beta, mt)
        pts[..., J["THUMB_DISTAL"] + k, :] = x
    # anatomical (r, d, v) -> OpenXR palm-local (X, Y, Z), centred on the palm joint
    s = 1.0 if side == "right" else -1.0
    rel = pts - _PALM
    local = np.stack([-s * rel[..., 0], -rel[..., 2], -rel[..., 1]], axis=-1)
    q = NEUTRAL_PALM_QUAT if palm_quat is None else np.asarray(palm_quat, float)
    rot = quat_to_matrix(np.broadcast_to(q, (*batch, 4)))
    world = np.einsum("...ij,...kj->...ki", rot, local) + np.asarray(palm_pos, float)[..., None, :]
    palm = np.concatenate([np.broadcast_to(np.asarray(palm_pos, float), (*batch, 3)),
                           np.broadcast_to(q, (*batch, 4))], axis=-1)
    return world, palm
