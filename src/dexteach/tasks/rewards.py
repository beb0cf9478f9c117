"""The tasks' reward functions: pure, batched functions of named quantities that return their named terms.

Two variants of each (the ``reward`` config field):

- ``"thesis"`` (default): the formulas of the thesis, eq. 20-24, exactly as printed;
- ``"bidexhands"``: the reference code (Bi-DexHands), with its distance gates on the manipulation bonus, its
  coefficient 2 (not 10) on Grasp-and-Place's object term, the two-hand door term, and the 180 degree cup goal
  (the goal angle is the cup task's business; here ``rot`` is the remaining angle).

The reward is the sum of the returned terms; every term is logged.
Inputs are (N,) tensors unless noted; distances in metres, angles in radians.
"""

from __future__ import annotations

import torch

Terms = dict[str, torch.Tensor]
VARIANTS = ("thesis", "bidexhands")


def fingertip_distance(tips: torch.Tensor, handle: torch.Tensor) -> torch.Tensor:
    """Eq. 20: sum over the five fingertips of their distance to the handle. tips (N, 5, 3), handle (N, 3)."""
    return torch.linalg.vector_norm(tips - handle.unsqueeze(-2), dim=-1).sum(-1)


def _gate(r_d: torch.Tensor, l_d: torch.Tensor, below: float) -> torch.Tensor:
    return ((r_d < below) & (l_d < below)).to(r_d.dtype)


def grasp_and_place(r_d: torch.Tensor, l_d: torch.Tensor, objects_dist: torch.Tensor, variant: str) -> Terms:
    """Eq. 21: exp(-10 r_d) + exp(-10 l_d) + 10 exp(-10 D(p_rh - p_lh)); the reference uses 2, not 10."""
    coef = 10.0 if variant == "thesis" else 2.0
    return {
        "right_reach": torch.exp(-10.0 * r_d),
        "left_reach": torch.exp(-10.0 * l_d),
        "objects_together": coef * torch.exp(-10.0 * objects_dist),
    }


def open_scissors(r_d: torch.Tensor, l_d: torch.Tensor, angle: torch.Tensor, variant: str) -> Terms:
    """Eq. 22: 2 - r_d - l_d + 5 (0.59 + theta); the reference pays the opening only if r_d, l_d < 0.7."""
    opening = 5.0 * (0.59 + angle)
    if variant == "bidexhands":
        opening = opening * _gate(r_d, l_d, 0.7)
    return {"bias": torch.full_like(r_d, 2.0), "right_dist": -r_d, "left_dist": -l_d, "opening": opening}


def close_door(r_d: torch.Tensor, l_d: torch.Tensor, handle_gap: torch.Tensor, variant: str,
               outward: bool = False) -> Terms:
    """Eq. 23: 3 - r_d - 2 |h_rh - h_lh| (the printed formula has no l_d term); ``handle_gap``: h_rh - h_lh.

    Reference: B - r_d - l_d + (1 - 2 |y_rh - y_lh|) if r_d, l_d < 0.5, with B = 2 inward and 6 outward.
    """
    gap = handle_gap.abs()
    if variant == "thesis":
        return {"bias": torch.full_like(r_d, 3.0), "right_dist": -r_d, "handle_gap": -2.0 * gap}
    return {
        "bias": torch.full_like(r_d, 6.0 if outward else 2.0),
        "right_dist": -r_d,
        "left_dist": -l_d,
        "closing": (1.0 - 2.0 * gap) * _gate(r_d, l_d, 0.5),
    }


def swing_cup(r_d: torch.Tensor, l_d: torch.Tensor, rot: torch.Tensor, variant: str) -> Terms:
    """Eq. 24: -r_d - l_d + 5 / (|rot| + 0.1) - 1; the reference pays the orientation only if r_d, l_d < 0.4."""
    orientation = 5.0 / (rot.abs() + 0.1) - 1.0
    if variant == "bidexhands":
        orientation = orientation * _gate(r_d, l_d, 0.4)
    return {"right_dist": -r_d, "left_dist": -l_d, "orientation": orientation}


def total(terms: Terms) -> torch.Tensor:
    """The reward: the sum of its terms."""
    first, *rest = terms.values()
    if not rest:
        return first.clone()
    out = first + rest[0]
    for v in rest[1:]:
        out += v
    return out
