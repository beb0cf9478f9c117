"""Typed configuration of a task instance, shared by all tasks (task modules subclass it for their extras)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

from dexteach.checks import Bound, check_fields
from dexteach.errors import DexteachError


@dataclass
class TaskConfig:
    """Settings every bimanual task understands. Unknown keys or bad values raise one clear error."""

    reward: Literal["thesis", "bidexhands"] = "thesis"
    """Reward formulas: the thesis's eq. 20-24 exactly, or the Bi-DexHands reference code (gates, coefficients)."""
    obs_layout: Literal["default", "reference", "thesis"] = "default"
    """Observation layout: ``default`` = the reference full state (417 / 425 dims) with continuous hand angles
    (see ``hand_euler``); ``reference`` = the reference full state bit for bit (absolute Euler angles in
    [0, 2 pi), a seam at every start pose); ``thesis`` = Table I's state: the reference plus the goal entries
    (+11 -> 428; 436 for grasp-and-place), with the reference's absolute angles as the thesis ran them."""
    hand_euler: Literal["layout", "start", "world"] = "layout"
    """The 2 x 3 ``hand_euler`` entries: ``start`` = the forearm's rotation since its start orientation as XYZ
    Euler angles in (-pi, pi] (0 at reset, continuous around it); ``world`` = the absolute orientation as
    Isaac Gym's ``get_euler_xyz`` (each angle in [0, 2 pi)); ``layout`` = ``start`` for the default layout,
    ``world`` for ``reference`` and ``thesis``."""
    noise_kind: Literal["held", "white", "gaussian"] = "held"
    """``held``: a per-env noise vector (magnitudes uniform in the range, random signs) drawn every
    ``noise_period`` steps and added to every step until the next draw; ``white``: such a draw every step;
    ``gaussian``: Isaac Gym's domain randomisation (the thesis preset): Gaussian white noise drawn every step
    plus a correlated Gaussian part redrawn every ``noise_period`` steps."""
    obs_noise: tuple[float, float] = (0.0, 0.0)
    """Table I N_O. ``held``/``white``: range (lo, hi) of the noise magnitude; ``gaussian``: (mean, sigma) of
    the white noise, as Isaac's ``range``. The thesis preset: Gaussian (0, 0.002)."""
    action_noise: tuple[float, float] = (0.0, 0.0)
    """Table I N_a, read as ``obs_noise``. The thesis preset: Gaussian (0, 0.05)."""
    obs_noise_correlated: tuple[float, float] = (0.0, 0.0)
    """``gaussian`` only: (mean, sigma) of the correlated observation noise (Isaac's ``range_correlated``)."""
    action_noise_correlated: tuple[float, float] = (0.0, 0.0)
    """``gaussian`` only: (mean, sigma) of the correlated action noise."""
    noise_period: int = 600
    """Table I f_n: control steps between two draws of the held or correlated noise (Isaac's ``frequency``)."""
    noise_schedule: Literal["none", "linear", "constant"] = "none"
    """``gaussian`` only: scale of the noise over the env's control steps (``global_step``: one per `step` call
    of the batch, i.e. per env): ``none`` = full from the start; ``linear`` = min(k, steps) / steps;
    ``constant`` = 0 before
    ``noise_schedule_steps``, then full (Isaac's schedules). As in Isaac, the scale is taken at each redraw
    (every ``noise_period`` steps) and held until the next."""
    noise_schedule_steps: int = 40000
    """Isaac's ``schedule_steps``: control steps until the noise reaches full scale."""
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
    obs_frame: Literal["env", "isaac_grid"] = "env"
    """Frame of the world positions in the observation (fingertips, hand centres, object, handles, goal).
    ``env``: each env's own frame. ``isaac_grid``: Isaac Gym's global frame as Bi-DexHands observes it, env i's
    x and y shifted by its place on the grid (``int(sqrt(num_envs))`` envs per row, ``2 x env_spacing`` apart,
    env 0 at the origin) before the +-``clip_obs`` clip, so that at 2048 envs all but the first two rows and
    columns of envs read those x or y as the clip value. A reference quirk, for the reference-PPO check; the
    start state stays the same in every env."""
    env_spacing: float = 1.5
    """Isaac Gym's ``envSpacing`` (half the grid pitch) for ``obs_frame='isaac_grid'``."""
    hand_start: Literal["dexteach", "reference"] = "dexteach"
    """Where the two hand mounts start: ``dexteach`` = the task's own poses, placed for our objects so that
    "reach" is a real subtask (every eq. 20 sum >= 1.4 x the reach threshold at reset); ``reference`` =
    Bi-DexHands' start positions, for the reference-PPO check. They differ on the inward door, the cup and our
    earlier scissors (``scissors_geometry="dexteach"``; docs/simulator.md, reset distances); on the inward door
    the reference pose starts within 1.4 x the reach threshold of the handles."""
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
    physics: Literal["dexteach", "reference"] = "reference"
    """Difficulty-setting physics parameters: ``reference`` = Bi-DexHands' (the default since 2026-12-23;
    docs/simulator.md, "Difficulty parameters"); ``dexteach`` = the values of earlier builds (full base force,
    lighter objects, MuJoCo's friction rule, no door spring). It fills every physics field below (and the
    task's own, e.g. ``door_density``) left at None; a field set explicitly wins."""
    base_linear_damping: float | None = None
    """Hand-base linear damping rate of MuJoCo's implicit damper, 1/s (slide damping = rate x hand mass): 100
    in both sets (Isaac's ``linear_damping``)."""
    base_angular_damping: float | None = None
    """Hand-base angular damping rate, 1/s (ball damping = rate x mean rotational inertia); as the linear one."""
    base_wrench_gain: float | None = None
    """Share of the commanded base force and torque that acts on the hand. ``dexteach``: 1; ``reference``: 1 -
    100 timestep (1/6 at 1/120), as PhysX 5 scales a damped articulation link's external force
    (`dexteach.sim.rig.physx_wrench_gain`): with the damping above it gives PhysX's terminal speed and its push
    force. ``base_linear_damping=600 base_angular_damping=600 base_wrench_gain=1`` is the model before
    2026-12-23 (the same speed, six times the push)."""
    friction_combine: Literal["max", "average"] | None = None
    """Sliding friction where an object geom meets a hand or the table (both friction 1): ``max`` = MuJoCo's
    rule (``dexteach``); ``average`` = PhysX's default rule, (f + 1) / 2 (``reference``)."""

    def __post_init__(self) -> None:
        """Fill the physics fields left at None from the ``physics`` set (`validate` checks the given ones)."""
        if not _number(self.timestep):
            return  # the reference damping follows the timestep; `validate` names the bad one
        for name, value in self.physics_values().items():
            if getattr(self, name) is None:
                setattr(self, name, value)

    def physics_values(self) -> dict[str, Any]:
        """The ``physics`` set's value of each physics field; task configs extend it with their own fields."""
        from dexteach.sim.rig import BASE_DAMPING, physx_wrench_gain

        ref = self.physics == "reference"
        return {"base_linear_damping": BASE_DAMPING, "base_angular_damping": BASE_DAMPING,
                "base_wrench_gain": physx_wrench_gain(BASE_DAMPING, self.timestep) if ref else 1.0,
                "friction_combine": "average" if ref else "max"}

    def validate(self) -> None:
        """Check every field's type and `BOUNDS` (one line naming the key), the noise pairs, the physics set."""
        gaussian = self.noise_kind == "gaussian"
        for name in NOISE_PAIRS:
            setattr(self, name, _noise_pair(name, getattr(self, name), gaussian))
        if self.physics == "reference" and _number(self.timestep) and self.timestep * 100.0 >= 1.0:
            raise DexteachError(f"physics=reference needs timestep < 0.01 s (PhysX damps 100 1/s), got "
                                f"{self.timestep}")  # first: __post_init__ filled the damping from this timestep
        check_fields(self, BOUNDS)
        for name, value in self.physics_values().items():
            given = getattr(self, name)
            setattr(self, name, value if given is None else _physics_value(type(self), name, given, value))

    def noise_on(self, which: str) -> bool:
        """Whether the ``"obs"`` or ``"action"`` noise can be non-zero."""
        white = self.obs_noise if which == "obs" else self.action_noise
        if self.noise_kind != "gaussian":
            return white[1] > 0
        corr = self.obs_noise_correlated if which == "obs" else self.action_noise_correlated
        return any(v != 0 for v in (*white, *corr))

    @property
    def euler_frame(self) -> str:
        """The resolved ``hand_euler`` choice: ``start`` or ``world``."""
        if self.hand_euler != "layout":
            return self.hand_euler
        return "start" if self.obs_layout == "default" else "world"


#: Defaults that changed on 2026-12-23 (the reference's physics and scissors), with their earlier values: a run
#: or a file that stores no full task config was made before then, so these fields take the earlier value unless
#: its overrides set them (`predating_overrides`).
CHANGED_DEFAULTS: dict[str, Any] = {"physics": "dexteach", "scissors_geometry": "dexteach"}
#: Fields added (or whose default changed) after demo files, start-state files and runs began storing the full
#: task config, with the value every build before them used: a stored config lacking one gets it
#: (`stored_config`), so a file recorded under the 600 1/s reference base model is rebuilt with that model, not
#: with today's share of the force on top, and one recorded before the physics sets with their ``dexteach``.
ADDED_FIELDS: dict[str, Any] = {"base_wrench_gain": 1.0, **CHANGED_DEFAULTS}


def _fields_of(cfg_type: type[TaskConfig] | None) -> set[str]:
    """The field names of ``cfg_type`` (the shared `TaskConfig` ones for None)."""
    return {f.name for f in dataclasses.fields(cfg_type or TaskConfig)}


def stored_config(cfg: dict[str, Any] | None, cfg_type: type[TaskConfig] | None = None) -> dict[str, Any] | None:
    """A full task config as a file or run stored it, with the `ADDED_FIELDS` it predates at their earlier values.

    Only fields of ``cfg_type`` (the task's config class; the shared ones for None) are added. A dict without
    ``timestep`` holds overrides only (older files), and is returned as it is.
    """
    if not cfg or "timestep" not in cfg:
        return cfg
    fields = _fields_of(cfg_type)
    return {**{k: v for k, v in ADDED_FIELDS.items() if k in fields}, **cfg}


def predating_overrides(cfg_type: type[TaskConfig] | None, overrides: dict[str, Any]) -> dict[str, Any]:
    """The overrides of a run or file that stores no full config, its earlier defaults pinned.

    Such a run or file was made before `CHANGED_DEFAULTS` changed, so the fields of ``cfg_type`` (the task's
    config class) among them that it does not set keep their earlier values. None (the toy env): unchanged.
    """
    if cfg_type is None:
        return dict(overrides)
    fields = _fields_of(cfg_type)
    return {**{k: v for k, v in CHANGED_DEFAULTS.items() if k in fields}, **overrides}


NOISE_PAIRS = ("obs_noise", "action_noise", "obs_noise_correlated", "action_noise_correlated")
MAX_NOISE = 10.0
"""Largest noise magnitude / mean / sigma: observations are clipped to +-clip_obs and actions lie in [-1, 1], so
more is no noise model but garbage (obs_noise=[1e9, 1e9] was accepted)."""
_AT_LEAST_1 = Bound(1, 1e9)
_POSITIVE_MASS = Bound(0, 100, lo_open=True)
#: Bounds of the physics-set fields, the tasks' own too (close_door, open_scissors, swing_cup): a key a config
#: lacks is never looked up. Damping rates, stiffness and masses stay well below where MuJoCo's step turns to
#: inf; the door's heights keep it standing on the floor below 2 m.
PHYSICS_BOUNDS = {
    "base_linear_damping": Bound(0, 1e6), "base_angular_damping": Bound(0, 1e6), "base_wrench_gain": Bound(0, 1e3),
    "door_density": Bound(0, 1e5, lo_open=True), "door_stiffness": Bound(0, 1e6),
    "door_spring_target": Bound(-math.pi, math.pi), "door_handle_height": Bound(0, 2, lo_open=True),
    "door_bottom": Bound(0, 1), "scissors_mass": _POSITIVE_MASS, "scissors_hinge_damping": Bound(0, 1e3),
    "cup_mass": _POSITIVE_MASS}
#: Per-field bounds of `TaskConfig` (subclasses inherit them; fields not listed: any finite value of their type).
BOUNDS = {TaskConfig: {
    "noise_period": _AT_LEAST_1, "noise_schedule_steps": _AT_LEAST_1, "timestep": Bound(0, 1, lo_open=True),
    "substeps": Bound(1, 1000), "max_episode_steps": Bound(0, 10**7), "solver_iterations": Bound(1, 10**4),
    "clip_obs": Bound(0, lo_open=True), "env_spacing": Bound(0, 1e6, lo_open=True),
    "explode_qvel": Bound(0, lo_open=True), "nthread": Bound(0, 1024),
    **PHYSICS_BOUNDS}}


def _number(v: Any) -> bool:
    """Whether `v` is a finite int or float (not a bool)."""
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _noise_pair(name: str, value: Any, gaussian: bool) -> tuple[float, float]:
    """A noise pair: (mean, sigma) with sigma >= 0 for Gaussian noise, else a magnitude range 0 <= lo <= hi.

    A single number x means (0, x) in both readings.
    """
    if isinstance(value, int | float) and not isinstance(value, bool):
        value = (0.0, value)
    ok = isinstance(value, list | tuple) and len(value) == 2 and all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and abs(v) <= MAX_NOISE
        for v in value)
    if gaussian and not (ok and value[1] >= 0.0):
        raise DexteachError(f"{name} must be (mean, sigma) with sigma >= 0, both within +-{MAX_NOISE:g} (or one "
                            f"number x for (0, x)), got {value!r}")
    if not gaussian and not (ok and 0.0 <= value[0] <= value[1]):
        raise DexteachError(f"{name} must be a range [lo, hi] with 0 <= lo <= hi <= {MAX_NOISE:g} (or one number "
                            f"x for [0, x]), got {value!r}")
    return float(value[0]), float(value[1])


def _physics_value(cfg_type: type, name: str, value: Any, like: Any) -> Any:
    """An explicitly set physics field, checked against its choices or the shape of its physics-set value."""
    from dexteach.errors import check_choice

    if isinstance(like, str):
        check_choice(name, value, [c for c in _literal_choices(cfg_type, name) or (like,) if c is not None])
        return value
    items = value if isinstance(value, list | tuple) else (value,)
    want = len(like) if isinstance(like, tuple) else 1
    if len(items) != want or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                                     and v >= 0 for v in items):
        shape = f"{want} numbers, each finite and >= 0" if want > 1 else "a finite number >= 0"
        raise DexteachError(f"{name} must be {shape}, got {value!r}")
    return tuple(float(v) for v in items) if isinstance(like, tuple) else float(items[0])


def _literal_choices(cfg_type: type, name: str) -> tuple[Any, ...] | None:
    """The choices of a ``Literal[...]`` field (with None when it is ``Literal[...] | None``), else None."""
    import types
    import typing

    hint = typing.get_type_hints(cfg_type).get(name)
    union = typing.get_origin(hint) in (typing.Union, types.UnionType)
    args = typing.get_args(hint) if union else (hint,)
    literal = [a for a in args if typing.get_origin(a) is Literal]
    if not literal:
        return None
    return (*typing.get_args(literal[0]), *((None,) if type(None) in args else ()))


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


#: The thesis preset: Table I's state (428 dims) and noise, as Isaac Gym's domain randomisation of the reference
#: task files ran it (white sigma 0.002 / 0.05 every step, correlated 0.001 / 0.015 redrawn every 600 steps,
#: linear schedule over the first 40 000 control steps).
THESIS_PRESET: dict[str, Any] = {
    "obs_layout": "thesis",
    "noise_kind": "gaussian",
    "obs_noise": (0.0, 0.002),
    "action_noise": (0.0, 0.05),
    "obs_noise_correlated": (0.0, 0.001),
    "action_noise_correlated": (0.0, 0.015),
    "noise_period": 600,
    "noise_schedule": "linear",
    "noise_schedule_steps": 40000,
}
PRESETS: dict[str, dict[str, Any]] = {"default": {}, "thesis": THESIS_PRESET}

__all__ = ["TaskConfig", "build_config", "PRESETS", "field"]
