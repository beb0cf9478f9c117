"""Base (wrist) PD controllers of Table A.2 / eq A.2: palm target pose -> 6 base action dims per hand.

``u = Kp * e + Kd * de/dt`` with ``e = (target - current) + residual``; position Kp 1000 / Kd 200, rotation
Kp 3000 / Kd 500. The rotation error is the rotation vector of ``q_target * q_current^-1`` (world frame, the
frame the sim applies base torques in), shortest way round. ``de/dt`` is the finite difference of ``e`` at the
control rate (60 Hz); it is 0 on the first step after `reset`.

Regularisation into [-1, 1] (Table A.2: "all the control signals are regularized into [-1,1]"): each channel is
divided by a saturation scale and then clipped, ``a = clip(u / scale, -1, 1)``. ``pos_scale`` / ``rot_scale`` are
config fields so they can be matched to the sim's force/torque scaling; ``scale = 1`` is a plain clamp (what a
literal reading gives: then a 1 mm error already saturates). Defaults: 100 (a 10 cm static position error
saturates) and 1500 (0.5 rad). Batched over hands: inputs (H, 3)/(H, 4), output (H, 6) = [force 3, torque 3].
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from dexteach.demos.quat import quat_conj, quat_mul, quat_to_rotvec
from dexteach.errors import DexteachError


@dataclass
class PDConfig:
    """Gains (Table A.2), control rate and the per-channel saturation scales of the regularisation."""

    kp_pos: float = 1000.0
    kd_pos: float = 200.0
    kp_rot: float = 3000.0
    kd_rot: float = 500.0
    rate_hz: float = 60.0
    pos_scale: float = 100.0  # PD units that map to a = 1 for the 3 force channels
    rot_scale: float = 1500.0  # ... for the 3 torque channels

    def to_dict(self) -> dict:
        """Plain dict (for dataset metadata)."""
        return asdict(self)


def rotation_error(target_quat: np.ndarray, current_quat: np.ndarray) -> np.ndarray:
    """Rotation vector (..., 3) taking ``current`` to ``target`` in the world frame."""
    return quat_to_rotvec(quat_mul(target_quat, quat_conj(current_quat)))


class BasePD:
    """Stateful PD on the palm pose of ``num_hands`` hands; call `reset` at each episode start."""

    def __init__(self, config: PDConfig | None = None, num_hands: int = 2):
        self.config = config or PDConfig()
        if self.config.pos_scale <= 0 or self.config.rot_scale <= 0 or self.config.rate_hz <= 0:
            raise DexteachError("PD pos_scale, rot_scale and rate_hz must be positive")
        self.num_hands = num_hands
        self._prev: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the previous error (the next derivative is 0)."""
        self._prev = None

    def error(self, target_pos, target_quat, cur_pos, cur_quat, residual=None) -> np.ndarray:
        """E (H, 6) = [target - current position, rotation vector error] (+ residual (H, 6))."""
        e = np.concatenate([np.asarray(target_pos, float) - np.asarray(cur_pos, float),
                            rotation_error(np.asarray(target_quat, float), np.asarray(cur_quat, float))], axis=-1)
        if e.shape != (self.num_hands, 6):
            raise DexteachError(f"PD expects {self.num_hands} hands: error shape {e.shape}")
        return e if residual is None else e + np.asarray(residual, float)

    def raw(self, e: np.ndarray) -> np.ndarray:
        """Unregularised PD output (H, 6) for error ``e``; advances the derivative state."""
        c = self.config
        de = np.zeros_like(e) if self._prev is None else (e - self._prev) * c.rate_hz
        self._prev = e.copy()
        kp = np.array([c.kp_pos] * 3 + [c.kp_rot] * 3)
        kd = np.array([c.kd_pos] * 3 + [c.kd_rot] * 3)
        return kp * e + kd * de

    def regularise(self, u: np.ndarray) -> np.ndarray:
        """``clip(u / scale, -1, 1)`` per channel (see the module docstring)."""
        c = self.config
        scale = np.array([c.pos_scale] * 3 + [c.rot_scale] * 3)
        return np.clip(u / scale, -1.0, 1.0)

    def __call__(self, target_pos, target_quat, cur_pos, cur_quat, residual=None) -> np.ndarray:
        """Base action dims (H, 6) in [-1, 1]: [force xyz, torque xyz]."""
        return self.regularise(self.raw(self.error(target_pos, target_quat, cur_pos, cur_quat, residual)))
