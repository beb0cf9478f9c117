"""Typed configuration of a task instance, shared by all tasks (task modules subclass it for their extras)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

from dexteach.errors import DexteachError


@dataclass
class TaskConfig:
    """Settings every bimanual task understands. Unknown keys or bad values raise one clear error."""

    reward: Literal["thesis", "bidexhands"] = "thesis"
    """Reward formulas: the thesis's eq. 20-24 exactly, or the Bi-DexHands reference code (gates, coefficients)."""
    obs_layout: Literal["reference", "thesis"] = "reference"
    """Observation layout: the reference full state (417 / 425 dims) or with the goal entries added (+11)."""
    obs_noise: tuple[float, float] = (0.0, 0.0)
    """Table I N_O: range of the observation-noise magnitude; the thesis preset uses (0, 0.002)."""
    action_noise: tuple[float, float] = (0.0, 0.0)
    """Table I N_a: range of the action-noise magnitude; the thesis preset uses (0, 0.05)."""
    noise_period: int = 600
    """Table I f_n: control steps between two draws of the noise (held in between)."""
    noise_kind: Literal["held", "white"] = "held"
    """``held``: a per-env noise vector (magnitudes uniform in the range, random signs) drawn every
    ``noise_period`` steps and added to every step until the next draw; ``white``: a fresh draw every step."""
    timestep: float = 1.0 / 120.0
    """Physics step in seconds (the reference: 120 Hz physics)."""
    substeps: int = 2
    """Physics steps per control step (2 -> 60 Hz control, as the reference)."""
    max_episode_steps: int = 0
    """Episode length in control steps; 0 = the task's reference length."""
    solver_iterations: int = 100
    """Newton solver iterations (MuJoCo's default; the solver averages ~1 per step on this scene)."""
    cone: Literal["pyramidal", "elliptic"] = "pyramidal"
    """Friction cone approximation."""
    clip_obs: float = 5.0
    """Observations are clipped to +- this value (the reference clips to 5)."""
    forearm_collision: bool = True
    """Keep the forearm's convex mesh in collisions (off brings MuJoCo Warp closer to the C engine)."""
    explode_qvel: float = 1.0e3
    """An env whose |qvel| exceeds this (or turns non-finite) is counted in ``info['nan_resets']`` and reset."""
    current_sensors: bool = True
    """C backend: end each step with the position/velocity stage so observations and rewards describe the state
    the step ended in (as Isaac Gym's refreshed tensors); False leaves them one substep behind, as after
    ``mj_step``, and steps 6-16 % faster (BENCHMARKS.md)."""
    nthread: int = 0
    """Physics threads for the C backend; 0 = every CPU this process may use."""

    def validate(self) -> None:
        """Check value ranges the type system does not."""
        for name in ("obs_noise", "action_noise"):
            setattr(self, name, _noise_range(name, getattr(self, name)))
        if self.substeps < 1 or self.noise_period < 1 or self.timestep <= 0:
            raise DexteachError("substeps and noise_period must be >= 1 and timestep > 0")


def _noise_range(name: str, value: Any) -> tuple[float, float]:
    """A noise magnitude range (lo, hi) with 0 <= lo <= hi; a single number x means (0, x)."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        value = (0.0, value)
    ok = isinstance(value, list | tuple) and len(value) == 2 and all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    if not ok or not 0.0 <= value[0] <= value[1]:
        raise DexteachError(f"{name} must be a range [lo, hi] with 0 <= lo <= hi (or one number x for [0, x]), "
                            f"got {value!r}")
    return float(value[0]), float(value[1])


def _literal_choices(cfg_type: type, name: str) -> tuple[Any, ...] | None:
    import typing

    hints = typing.get_type_hints(cfg_type)
    hint = hints.get(name)
    if typing.get_origin(hint) is Literal:
        return typing.get_args(hint)
    return None


def build_config(cfg_type: type[TaskConfig], overrides: dict[str, Any]) -> TaskConfig:
    """Instantiate ``cfg_type`` from keyword overrides, with a readable error for unknown keys or choices."""
    from dexteach.errors import check_choice

    fields = {f.name for f in dataclasses.fields(cfg_type)}
    for key, value in overrides.items():
        if key not in fields:
            raise DexteachError(f"unknown config key {key!r}; valid keys: {', '.join(sorted(fields))}")
        choices = _literal_choices(cfg_type, key)
        if choices is not None:
            check_choice(key, value, choices)
    cfg = cfg_type(**{k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()})
    cfg.validate()
    return cfg


#: The thesis preset (Table I): noise on.
THESIS_PRESET: dict[str, Any] = {"obs_noise": (0.0, 0.002), "action_noise": (0.0, 0.05)}
PRESETS: dict[str, dict[str, Any]] = {"default": {}, "thesis": THESIS_PRESET}

__all__ = ["TaskConfig", "build_config", "PRESETS", "field"]
