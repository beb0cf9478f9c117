"""Batched rotation helpers in torch (quaternions w, x, y, z, as MuJoCo).

The env calls these every step on (num_envs, 2, ...) tensors, where each torch op costs a few microseconds
whatever its size (more right after a physics step: BENCHMARKS.md), so they are written as few ops over stacked
operands: a Hamilton product is one multiply against a (4, 4) matrix of signed entries of the right factor and
three adds (`right_matrix`, `mul_right`); the Euler angles of a rotation since a start orientation are one matrix
product of the frame's axes (MuJoCo sensors) with constant weights and three transcendental calls
(`euler_weights`, `euler_from_axes`).
"""

from __future__ import annotations

import numpy as np
import torch

# Hamilton product a * b: component k is sum over t of SIGN[k][t] * a[t] * b[FACTOR[k][t]], in term order t
_FACTOR = ((0, 1, 2, 3), (1, 0, 3, 2), (2, 3, 0, 1), (3, 2, 1, 0))
_SIGN = ((1, -1, -1, -1), (1, 1, 1, -1), (1, -1, 1, 1), (1, 1, -1, 1))

def quat_conj(q: torch.Tensor) -> torch.Tensor:
    """Conjugate of (..., 4) quaternions."""
    return torch.cat([q[..., :1], -q[..., 1:]], dim=-1)


def right_matrix(b: torch.Tensor) -> torch.Tensor:
    """The (..., 4, 4) signed entries of right factors ``b`` (..., 4), for `mul_right`.

    ``mul_right(a, right_matrix(b))`` is ``a * b``; build it once for a constant right factor (a goal, a start
    orientation).
    """
    factor = torch.tensor(_FACTOR, device=b.device)
    sign = torch.tensor(_SIGN, dtype=b.dtype, device=b.device)
    return b[..., factor] * sign


def mul_right(a: torch.Tensor, m: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
    """Hamilton product a * b of (..., 4) quaternions ``a`` and ``m = right_matrix(b)`` (broadcast), into ``out``."""
    terms = a.unsqueeze(-2) * m  # (..., component, term)
    prod = torch.add(terms[..., 0], terms[..., 1], out=out)
    prod += terms[..., 2]
    prod += terms[..., 3]
    return prod


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a * b of (..., 4) quaternions."""
    return mul_right(a, right_matrix(b))


def quat_angle(q: torch.Tensor) -> torch.Tensor:
    """Rotation angle of (..., 4) unit quaternions: ``2 asin(min(1, |xyz(q)|))``."""
    return 2.0 * torch.asin(torch.clamp(torch.linalg.vector_norm(q[..., 1:], dim=-1), max=1.0))


def quat_angle_to(q: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """Rotation angle between orientations: ``2 asin(min(1, |xyz(q * conj(goal))|))`` (Bi-DexHands' ``rot``)."""
    return quat_angle(quat_mul(q, quat_conj(goal)))


#: The five rotation-matrix entries the XYZ Euler angles need, as (row, column, sign): the roll numerator
#: R[2, 1], the yaw numerator R[1, 0], their denominators R[2, 2], R[0, 0], and the pitch sine -R[2, 0]
_EULER_ENTRIES = ((2, 1, 1.0), (1, 0, 1.0), (2, 2, 1.0), (0, 0, 1.0), (2, 0, -1.0))


def euler_weights(starts: np.ndarray) -> np.ndarray:
    """The (9 m, 5 m) map from m frames' axes to `_EULER_ENTRIES` of their rotations since ``starts`` (m, 3, 3).

    A frame's axes are its x, y and z axes in world coordinates (MuJoCo's ``framexaxis``, ``frameyaxis``,
    ``framezaxis`` sensors, nine numbers: entry ``3 k + i`` is R[i, k]); its rotation since the start is
    R_rel = R start^T, so each entry R_rel[i, j] = sum_k R[i, k] start[j, k] is linear in the axes. The map is
    block-diagonal, one (9, 5) block per frame, so that one matrix product serves all frames. Identity starts
    give the absolute angles.
    """
    starts = np.asarray(starts, dtype=np.float64)
    m, n = len(starts), len(_EULER_ENTRIES)
    w = np.zeros((9 * m, n * m))
    for f, start in enumerate(starts):
        for o, (i, j, sign) in enumerate(_EULER_ENTRIES):
            for k in range(3):
                w[9 * f + 3 * k + i, n * f + o] = sign * start[j, k]
    return w


def euler_from_axes(axes: torch.Tensor, weights: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """Extrinsic XYZ Euler angles (roll, pitch, yaw) of m frames' rotations since their starts, into ``out``.

    ``axes`` (N, 9 m): the frames' axes (see `euler_weights`); ``weights``: `euler_weights` of the starts;
    ``out`` (N, m, 3). Roll and yaw come from ``atan2`` in [-pi, pi], pitch from ``asin`` in [-pi/2, pi/2]: the
    quaternion formulas 2 (w x + y z) / (1 - 2 (x^2 + y^2)) etc. read off the rotation matrix, in one product
    and three transcendental calls.
    """
    e = (axes @ weights).view(out.shape[0], -1, len(_EULER_ENTRIES))  # (N, m, 5)
    torch.atan2(e[..., 0:2], e[..., 2:4], out=out[..., 0::2])
    torch.asin(e[..., 4].clamp_(-1.0, 1.0), out=out[..., 1])
    return out
