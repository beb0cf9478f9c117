"""The batched two-hand environment every task derives from.

A task module declares its scene (objects, hand placements), its named quantities, reward terms, failure and
success predicates and its subtasks; this base owns everything shared: composing and compiling the scene,
resolving names to indices once, applying the 52-d action (`dexteach.sim.actions`: world-frame base wrench +
joint targets), the observation gather plan, auto-reset, NaN handling and state round trips. Table I noise lives
in `dexteach.tasks.noise`.

All per-step work is batched torch over (num_envs, ...) tensors; the physics engine is behind a `Backend`. At the
`small` preset's 64 envs a torch op costs about as much whatever its size, so the step is kept to few ops: index
tensors and constants are built once, the named quantities come from one gather, the actions are written
into the engine's fields with ``out=`` (`BENCHMARKS.md`, simulator section).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import mujoco
import numpy as np
import torch

from dexteach.errors import DexteachError
from dexteach.sim import actions as A
from dexteach.sim import constants as C
from dexteach.sim import objects, rig
from dexteach.sim.backend import Backend, CBackend
from dexteach.sim.math import euler_from_axes, euler_weights, mul_right, quat_conj, right_matrix
from dexteach.sim.memory import check_num_envs
from dexteach.sim.pools import DEFAULT_POOL, PoolSize
from dexteach.tasks import rewards as R
from dexteach.tasks.config import TaskConfig
from dexteach.tasks.noise import TableINoise
from dexteach.tasks.observations import ObsPlan, ObsSlice
from dexteach.threads import single_thread


@dataclass
class Quantities:
    """Named per-env quantities of one step, from which observations, rewards and predicates are computed.

    Shapes: fingertips (N, 2, 5, 3) (hand order right, left); handles (N, 2, 3); dist (N, 2) = eq. 20's r_d, l_d;
    obj_pos (N, 3), obj_quat (N, 4); forearm_quat (N, 2, 4) (the hand_euler input); ``extra`` holds
    task-specific entries by name.
    """

    fingertips: torch.Tensor
    handles: torch.Tensor
    dist: torch.Tensor
    obj_pos: torch.Tensor
    obj_quat: torch.Tensor
    forearm_quat: torch.Tensor
    extra: dict[str, torch.Tensor]


#: Columns of the quantities' one gather from the sensors (`BimanualTask._read`): 2 x 5 fingertips, 2 handles,
#: object position and orientation, the two forearm orientations and their axes (the hand_euler input).
_TIPS, _HANDLES, _OBJ_POS, _OBJ_QUAT, _FOREARM_QUATS, _FOREARM_AXES = slice(0, 30), slice(30, 36), slice(36, 39), \
    slice(39, 43), slice(43, 51), slice(51, 69)


class BimanualTask(ABC):
    """Base of the four tasks; see the module docstring. Implements the `dexteach.vec_env.VecEnv` contract."""

    name: ClassVar[str]
    config_type: ClassVar[type[TaskConfig]] = TaskConfig
    subtasks: ClassVar[tuple[str, ...]] = ("reach", "manipulation")
    episode_length: ClassVar[int]
    transition_scale: ClassVar[float] = 0.5  # the reference's base force factor (see `force_scale`)
    orientation_scale: ClassVar[float] = 0.1  # ... and base torque factor (see `torque_scale`)
    object_body: ClassVar[str]
    handle_sites: ClassVar[tuple[str, str]]
    reach_threshold: ClassVar[float] = 0.5  # eq. 20 distance (sum over 5 tips, i.e. 10 cm mean) for "reached"
    reward_range: tuple[float, float] = (0.0, 1.0)
    warp_pool: ClassVar[PoolSize] = DEFAULT_POOL  # MuJoCo Warp contact/constraint pools; each task measures its own
    camera: ClassVar[tuple[tuple[float, float, float], tuple[float, float, float]]] = (
        (-0.75, -0.55, 1.25), (0.2, 0.0, 0.62))  # overview camera: position, target

    def __init__(self, num_envs: int, seed: int = 0, device: str = "cpu", config: TaskConfig | None = None,
                 backend: str = "c") -> None:
        self.cfg = config or self.config_type()
        self.cfg.validate()
        self.num_envs = int(num_envs)
        self.substeps = self.cfg.substeps
        self.max_episode_steps = self.cfg.max_episode_steps or self.episode_length
        spec = rig.new_scene(self.cfg.timestep, self.cfg.solver_iterations, self.cfg.cone)
        self.build_scene(spec)
        objects.combine_friction(spec, self.cfg.friction_combine)  # the objects' geoms, before the hands come
        for hand in C.HANDS:
            rig.add_hand(spec, hand, self.hand_placements()[hand], forearm_collision=self.cfg.forearm_collision,
                         linear_damping=self.cfg.base_linear_damping, angular_damping=self.cfg.base_angular_damping)
        rig.add_body_sensors(spec, self.object_body)
        for site in self.handle_sites:
            rig.add_site_pos_sensor(spec, site)
        self.add_sensors(spec)
        rig.add_camera(spec, "overview", *self.camera)
        self.spec = spec
        self.model: mujoco.MjModel = spec.compile()
        self._qpos_home = self.home_qpos(self.model.qpos0.copy())
        spec.add_key(name="home", qpos=self._qpos_home.tolist())
        self.model = spec.compile()
        self._home_key = self.model.key("home").id
        if backend == "c":  # refuse a batch that cannot fit in memory before allocating it
            check_num_envs(self.model, self.num_envs, self.name)
        self.backend: Backend = self._make_backend(backend, device)
        self.device = self.backend.device
        self._resolve()
        self._gen = torch.Generator(device=self.device)  # on the env's device: per-step noise needs no copy
        self._seed = seed
        self._gen.manual_seed(seed)
        n, dev = self.num_envs, self.device
        self.episode_step = torch.zeros(n, dtype=torch.long, device=dev)
        self.global_step = 0
        self.last_actions = torch.zeros(n, C.ACTION_DIM, device=dev)
        self._noise = TableINoise(self.cfg, n, self.obs_dim, C.ACTION_DIM, self._gen, dev)
        self._obs = torch.zeros(n, self.obs_dim, device=dev)
        self._grid: torch.Tensor | None = None  # the start state's observation is taken in the env's frame
        self._home_rows, self._home_obs = self._start_state()
        self._grid = self._grid_offsets()  # (N, obs_dim) with obs_frame='isaac_grid', else None
        self._home_reset = self._home_obs if self._grid is None else \
            (self._home_obs + self._grid).clamp_(-self.cfg.clip_obs, self.cfg.clip_obs)  # what a reset observes

    # ---- what each task declares -------------------------------------------------------------------------
    @abstractmethod
    def build_scene(self, spec: mujoco.MjSpec) -> None:
        """Add the table and the objects."""

    @abstractmethod
    def placements(self) -> dict[str, rig.HandPlacement]:
        """Start poses of the two hand mounts."""

    def reference_placements(self) -> dict[str, rig.HandPlacement]:
        """Bi-DexHands' start poses (``hand_start='reference'``); by default the task's own, where they agree."""
        return self.placements()

    def hand_placements(self) -> dict[str, rig.HandPlacement]:
        """The start poses in use: `placements` or, with ``hand_start='reference'``, `reference_placements`."""
        return self.reference_placements() if self.cfg.hand_start == "reference" else self.placements()

    def add_sensors(self, spec: mujoco.MjSpec) -> None:  # noqa: B027 - optional hook
        """Extra sensors a task needs beyond the object pose and the two handle points."""

    def home_qpos(self, qpos0: np.ndarray) -> np.ndarray:
        """The reset configuration; by default the model's (hands straight, objects where built)."""
        return qpos0

    def extra_quantities(self, src: torch.Tensor, q: Quantities) -> dict[str, torch.Tensor]:
        """Task-specific named quantities from the source rows ``[qpos | qvel | qfrc | sensordata | ...]``.

        ``q`` holds the shared quantities (its ``extra`` still empty).
        """
        return {}

    def extra_obs(self, plan: ObsPlan) -> None:
        """The task's entries after the object block (default: the two handle points)."""
        for i, site in enumerate(self.handle_sites):
            plan.linear(f"object/handle_{C.HANDS[i]}_pos", self._sensor(f"{site}_pos"))

    def goal_pose(self) -> np.ndarray:
        """Goal pose (pos, quat) of the object for the ``thesis`` observation layout."""
        return np.concatenate([self._home_obj_pose[:3], self._home_obj_pose[3:]])

    @abstractmethod
    def reward_terms(self, q: Quantities) -> R.Terms:
        """Named reward terms (their sum is the reward)."""

    @abstractmethod
    def failure(self, q: Quantities) -> torch.Tensor:
        """(N,) bool: the episode ends early (terminated)."""

    @abstractmethod
    def success(self, q: Quantities) -> torch.Tensor:
        """(N,) bool: the task's success criterion."""

    def reach_done(self, q: Quantities) -> torch.Tensor:
        """(N,) bool: the "reach" subtask is complete (both hands' eq. 20 distances below the threshold)."""
        return (q.dist < self.reach_threshold).all(dim=-1)

    # ---- construction helpers ---------------------------------------------------------------------------
    def _make_backend(self, backend: str, device: str) -> Backend:
        from dexteach.errors import DexteachError, check_choice

        check_choice("backend", backend, ("c", "warp"))
        if backend == "c":
            if torch.device(device).type != "cpu":
                raise DexteachError(f"the C backend runs on the CPU; got device={device!r} (use backend='warp')")
            return CBackend(self.model, self.num_envs, nthread=self.cfg.nthread or None,
                            current_sensors=self.cfg.current_sensors)
        from dexteach.sim.warp_backend import WarpBackend  # optional extra

        return WarpBackend(self.model, self.num_envs, device=device, pool=self.warp_pool)

    def _sensor(self, name: str) -> np.ndarray:
        s = self.model.sensor(name)
        return self._sd_base + s.adr[0] + np.arange(s.dim[0])

    def _action_targets(self, act_ids: list[int]) -> None:
        """How `apply_actions` writes the actions into the engine's fields.

        The joint targets go into one slice of ``ctrl`` when the 40 actuators are contiguous in action order (they
        are in the rig), the two base wrenches into a strided view of ``xfrc_applied``; index writes otherwise.
        """
        lo = act_ids[0]
        self._ctrl_cols = slice(lo, lo + len(act_ids)) if act_ids == list(range(lo, lo + len(act_ids))) else None
        right, left = (self.model.body(C.name(h, "forearm")).id for h in C.HANDS)
        self._forearm_rows = slice(right, left + 1, left - right) if left > right else None
        force, torque = A.FORCE.stop - A.FORCE.start, C.BASE_DIMS - A.TORQUE.start
        scale = [self.force_scale] * force + [self.torque_scale] * torque
        self._wrench_scale = torch.as_tensor(scale, dtype=self._dtype, device=self.device)

    def _resolve(self) -> None:
        m = self.model
        self._nq, self._nv = m.nq, m.nv
        self._sd_base = m.nq + 2 * m.nv  # source row: [qpos | qvel | qfrc | sensordata]
        jq, jd, lo, hi = [], [], [], []
        for hand in C.HANDS:
            for j in C.JOINTS:
                jnt = m.joint(C.name(hand, j))
                jq.append(m.jnt_qposadr[jnt.id])
                jd.append(m.jnt_dofadr[jnt.id])
                lo.append(jnt.range[0])
                hi.append(jnt.range[1])
        jq, jd, lo, hi = (np.asarray(v).reshape(2, -1) for v in (jq, jd, lo, hi))
        act_ids, a_lo, a_hi = [], [], []
        for hand in C.HANDS:
            for j in C.ACTUATED:
                a = m.actuator(C.name(hand, f"A_{j}"))
                act_ids.append(a.id)
                a_lo.append(a.ctrlrange[0])
                a_hi.append(a.ctrlrange[1])
        dev = self.device
        self._dtype: torch.dtype = self.backend.dtype  # the task layer computes in it: float64 (C), float32 (warp)
        t = lambda x, dt=None: torch.as_tensor(np.asarray(x), dtype=dt or self._dtype, device=dev)  # noqa: E731
        self._act_ids = t(act_ids, torch.long)
        mid, half = A.ctrl_mid_half(a_lo, a_hi)
        self._act_mid, self._act_half = t(mid), t(half)
        self._joint_cols = t(A.joint_columns(), torch.long)
        self._forearm_ids = t([m.body(C.name(h, "forearm")).id for h in C.HANDS], torch.long)
        self._action_targets(act_ids)
        # the named quantities' sensor columns, gathered in one op (`_read` splits them)
        tips = [self._sensor(C.name(h, f"fingertip_{f}_pos")) for h in C.HANDS for f in C.FINGERS]  # (2 x 5) x 3
        handles = [self._sensor(f"{s}_pos") for s in self.handle_sites]
        ob = self.object_body
        forearm_quats = [self._sensor(f"{C.name(h, 'forearm')}_quat") for h in C.HANDS]
        forearm_axes = [self._sensor(f"{C.name(h, 'forearm')}_{k}") for h in C.HANDS for k in ("xaxis", "yaxis",
                                                                                                "zaxis")]
        self._qty_index = t(np.concatenate([*tips, *handles, self._sensor(f"{ob}_pos"), self._sensor(f"{ob}_quat"),
                                            *forearm_quats, *forearm_axes]) - self._sd_base, torch.long)
        assert self._qty_index.numel() == _FOREARM_AXES.stop  # the split in `_read`
        d = mujoco.MjData(m)
        d.qpos[:] = self._qpos_home
        mujoco.mj_kinematics(m, d)
        obj = m.body(self.object_body).id
        self._home_obj_pose = np.concatenate([d.xpos[obj], d.xquat[obj]])
        # hand_euler: the rotation since the start orientation (default layout) or the absolute one (reference)
        start = np.stack([d.xmat[m.body(C.name(h, "forearm")).id].reshape(3, 3) for h in C.HANDS])  # (2, 3, 3)
        self._euler_weights = t(euler_weights(start if self.cfg.euler_frame == "start" else np.stack([np.eye(3)] * 2)))
        self._qpos_home_t = t(self._qpos_home)
        self._build_obs_plan(jq, jd, lo, hi)

    def _build_obs_plan(self, jq: np.ndarray, jd: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        plan = ObsPlan()
        nq, nv = self._nq, self._nv
        euler, last = [], []
        for h, hand in enumerate(C.HANDS):
            plan.linear(f"{hand}/joint_pos", jq[h], 2.0 / (hi[h] - lo[h]), -(hi[h] + lo[h]) / (hi[h] - lo[h]))
            plan.linear(f"{hand}/joint_vel", nq + jd[h], 0.2)
            plan.linear(f"{hand}/joint_force", nq + nv + jd[h], 10.0)
            tips = [np.concatenate([self._sensor(C.name(hand, f"fingertip_{f}_{k}"))
                                    for k in ("pos", "quat", "linvel", "angvel")]) for f in C.FINGERS]
            plan.linear(f"{hand}/fingertip_state", np.concatenate(tips))
            ft = [np.concatenate([self._sensor(C.name(hand, f"ft_{f}_{k}")) for k in ("force", "torque")])
                  for f in C.FINGERS]
            plan.linear(f"{hand}/fingertip_force_torque", np.concatenate(ft), 10.0)
            plan.linear(f"{hand}/hand_pos", self._sensor(f"{C.name(hand, 'hand_center')}_pos"))
            euler.append(plan.block(f"{hand}/hand_euler", 3))
            last.append(plan.block(f"{hand}/last_actions", C.HAND_ACTION_DIMS))
        ob = self.object_body
        plan.linear("object/pose", np.concatenate([self._sensor(f"{ob}_pos"), self._sensor(f"{ob}_quat")]))
        plan.linear("object/linvel", self._sensor(f"{ob}_linvel"))
        plan.linear("object/angvel", self._sensor(f"{ob}_angvel"), 0.2)
        self._goal: ObsSlice | None = None
        if self.cfg.obs_layout == "thesis":
            self._goal = plan.block("goal/pose", 7)
            self._goal_rel = plan.block("goal/object_to_goal_quat", 4)
        self.extra_obs(plan)
        dev = self.device
        self.obs_plan = plan
        self.obs_dim = plan.size
        self.action_dim = C.ACTION_DIM
        index, scale, offset = plan.finalize(self._sd_base + self.model.nsensordata)
        self._obs_index = torch.as_tensor(index, dtype=torch.long, device=dev)
        self._obs_scale = torch.as_tensor(scale, dtype=self._dtype, device=dev)
        self._obs_offset = torch.as_tensor(offset, dtype=self._dtype, device=dev)
        self._goal_pose_t = torch.as_tensor(self.goal_pose(), dtype=torch.float32, device=dev)
        goal = self._goal_pose_t.to(self._dtype)  # rounded to float32 first, as the layout has always had it
        self._goal_row = goal  # the goal entries of the computed blocks
        self._goal_entry_conj = right_matrix(quat_conj(goal[3:]))  # for the object-to-goal quaternion
        self._n_computed = plan.n_computed

    # ---- the VecEnv contract ----------------------------------------------------------------------------
    def seed(self, seed: int) -> None:
        """Re-seed the noise generator."""
        self._seed = seed
        self._gen.manual_seed(seed)

    def reset(self) -> torch.Tensor:
        """Reset every env to its start state; returns obs (N, obs_dim)."""
        with single_thread():
            return self._reset_all()

    def _reset_all(self) -> torch.Tensor:
        all_ids = torch.arange(self.num_envs, device=self.device)
        self.global_step = 0
        self._noise.redraw(all_ids, self.global_step)
        self._noise.draw_obs_white(self.global_step)
        # a full reset is rare: let the engine do it, so that every field (sensors included) is current
        self.backend.reset_to_key(all_ids, self._home_key)
        self.episode_step.zero_()
        self.last_actions.zero_()
        self._obs = self._observe(self._read(self.last_actions)[1])
        return self._obs.clone()

    def _grid_offsets(self) -> torch.Tensor | None:
        """Each env's Isaac Gym grid offset on the x and y columns of every world position (`obs_frame`)."""
        if self.cfg.obs_frame != "isaac_grid":
            return None
        m = self.model
        xy_src: dict[int, int] = {}  # source column -> 0 (x) or 1 (y)
        for i in range(m.nsensor):
            if m.sensor(i).name.endswith("_pos"):
                cols = self._sensor(m.sensor(i).name)
                xy_src[int(cols[0])], xy_src[int(cols[1])] = 0, 1
        index = self._obs_index.cpu().numpy()
        axis = np.array([xy_src.get(int(c), -1) for c in index])
        if self._goal is not None:
            axis[self._goal.start : self._goal.start + 2] = (0, 1)
        per_row = max(1, int(np.sqrt(self.num_envs)))
        env = np.arange(self.num_envs)
        origin = np.stack([env % per_row, env // per_row], axis=1) * 2.0 * self.cfg.env_spacing  # (N, 2)
        grid = np.zeros((self.num_envs, self.obs_dim), np.float32)
        for a in (0, 1):
            grid[:, axis == a] = origin[:, a : a + 1]
        return torch.as_tensor(grid, device=self.device)

    def _start_state(self) -> tuple[dict[str, np.ndarray], torch.Tensor]:
        """The start state's rows and clean observation, for the cheap auto-resets.

        Computed once at construction (env 0 reset to the home key), so that an env restored with `set_state`
        without a `reset` can auto-reset too. Touches no noise or RNG: `reset` gives what it gave before.
        """
        first = torch.zeros(1, dtype=torch.long, device=self.device)
        with single_thread():
            self.backend.reset_to_key(first, self._home_key)
            rows = {k: v[0].copy() for k, v in self.backend.get_state().items()}
            obs = self._observe_clean(self._read(self.last_actions[first], rows=slice(0, 1))[1])[0]
        return rows, obs

    def step(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor,
                                                    dict[str, Any]]:
        """Apply actions (N, 52) in [-1, 1] for one control step; finished envs are reset automatically."""
        with single_thread():
            return self._step(actions)

    def _step(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor,
                                                     dict[str, Any]]:
        a = self._checked_actions(actions)
        # a non-finite component would reach the physics (MuJoCo silently resets such an env) and the observed
        # last actions: the env gets a zero action instead and is handled as unstable (zero reward, truncated,
        # reset, counted in info["nan_resets"])
        finite = (a - a).eq_(0.0).all(dim=1)  # torch.isfinite in two ops: a - a is NaN for inf and NaN
        a = torch.where(finite[:, None], a, 0.0).clamp_(-1.0, 1.0)
        noise, k = self._noise, self.global_step
        if noise.redraw_due(k):
            noise.redraw(None, k)
        if noise.on["action"]:
            a = (a + noise.act_held + noise.white("action", k)).clamp(-1.0, 1.0)
        noise.draw_obs_white(k)
        self.apply_actions(a)
        # MuJoCo resets a diverging simulation itself (warning + time back to 0): less than half the step's time
        # passed means that happened
        time_min = self.backend.field("time") + 0.5 * self.substeps * self.cfg.timestep
        self.backend.step(self.substeps)
        self.global_step += 1
        self.episode_step += 1
        self.last_actions.copy_(a)  # in place: the buffers stay normal tensors under inference_mode
        q, row = self._read(self.last_actions)
        bad = ~(self._stable(row, time_min) & finite)
        # a pool overflow (MuJoCo Warp: contacts/constraint rows beyond its fixed pools, wrong physics) is handled
        # like an instability (zero reward, truncated, reset); the C engine never overflows (None)
        over = self.backend.overflow()
        unstable = bad
        if over is not None:
            bad = bad | over
        obs = self._observe(row)
        terms = self.reward_terms(q)
        reward = torch.where(bad, 0.0, R.total(terms).float())
        good = ~bad
        terminated = self.failure(q) & good
        truncated = (self.episode_step >= self.max_episode_steps) | bad
        info: dict[str, Any] = {
            "success": self.success(q) & good,
            "subtask_done": self.reach_done(q),
            "reward_terms": {k: v.float() for k, v in terms.items()},
            "nan_resets": unstable,
            "dist": q.dist.float(),
        }
        if over is not None:  # (N,) bool per step; info["overflow"].sum() is the count
            info["overflow"] = over
        done = terminated | truncated
        if self.backend.masked_resets:  # device-side resets, no host sync per step
            return self._finish_masked(obs, reward, terminated, truncated, info, done)
        ids = done.nonzero().flatten()
        if ids.numel():
            final = obs.clone()
            self._reset_envs(ids, done)
            torch.where(done[:, None], self._reset_obs(), obs, out=obs)
            info["final_obs"] = final
        else:
            info["final_obs"] = obs
        self._obs = obs
        return obs.clone(), reward, terminated, truncated, info

    def _checked_actions(self, actions: Any) -> torch.Tensor:
        """The actions as a float32 tensor on the env's device, or one clear error for a wrong shape or dtype."""
        want = (self.num_envs, C.ACTION_DIM)
        t = actions if isinstance(actions, torch.Tensor) else None
        if t is None:
            try:
                t = torch.as_tensor(np.asarray(actions))
            except (TypeError, ValueError, RuntimeError) as exc:
                raise DexteachError(f"actions must be a float tensor of shape (num_envs, {C.ACTION_DIM}) = {want},"
                                    f" got {type(actions).__name__}: {exc}".splitlines()[0]) from None
        if not t.is_floating_point() or tuple(t.shape) != want:
            raise DexteachError(f"actions must be a float tensor of shape (num_envs, {C.ACTION_DIM}) = {want}, "
                                f"got {t.dtype} {tuple(t.shape)}")
        return t.to(device=self.device, dtype=torch.float32)

    def _finish_masked(self, obs: torch.Tensor, reward: torch.Tensor, terminated: torch.Tensor,
                       truncated: torch.Tensor, info: dict[str, Any], done: torch.Tensor
                       ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]:
        """The end of `_step` for backends with device-side masked resets (no ``nonzero`` host sync).

        Same values as the index path: finished envs get the start state, step 0, zero last actions and the start
        observation plus their noise; ``final_obs`` is the pre-reset observation.
        """
        info["final_obs"] = obs.clone()
        self.backend.write_rows_masked(done, self._home_rows)
        self.episode_step.masked_fill_(done, 0)
        self.last_actions.masked_fill_(done[:, None], 0.0)
        obs = torch.where(done[:, None], self._reset_obs(), obs)
        self._obs = obs
        return obs.clone(), reward, terminated, truncated, info

    def get_state(self) -> dict[str, Any]:
        """Everything needed to continue exactly: physics state, counters, last actions, noise and RNG."""
        return {
            "physics": self.backend.get_state(),
            "episode_step": self.episode_step.clone(),
            "global_step": self.global_step,
            "last_actions": self.last_actions.clone(),
            "obs_noise": self._noise.obs_held.clone(),
            "act_noise": self._noise.act_held.clone(),
            "rng": self._gen.get_state(),
            "obs": self._obs.clone(),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a `get_state` snapshot (the next observation is recomputed from it)."""
        self.backend.set_state(state["physics"])
        self.episode_step = state["episode_step"].clone().to(self.device)
        self.global_step = int(state["global_step"])
        self.last_actions = state["last_actions"].clone().to(self.device)
        self._noise.obs_held = state["obs_noise"].clone().to(self.device)
        self._noise.act_held = state["act_noise"].clone().to(self.device)
        self._gen.set_state(state["rng"])
        if "obs" in state:  # the observation as it was (acceleration-stage fields differ after a forward)
            self._obs = state["obs"].clone().to(self.device)
        else:
            self._obs = self._observe(self._read(self.last_actions)[1])

    def observation(self) -> torch.Tensor:
        """The current observation (N, obs_dim), without stepping."""
        return self._obs.clone()

    def quantities(self) -> Quantities:
        """The named quantities of the current state (valid after `reset`, `step` or `set_state`).

        For envs auto-reset inside the last `step` they still describe the state the episode ended in (like
        ``info["final_obs"]``); their fields become current with the next step.
        """
        with single_thread():
            return self._read(self.last_actions)[0]

    def clean_observation(self) -> torch.Tensor:
        """The observation of the backend's current fields without noise (N, obs_dim), without stepping.

        `observation` is what the last step returned (noise included); this recomputes it from the fields, so
        two backends given the same fields can be compared.
        """
        with single_thread():
            return self._observe_clean(self._read(self.last_actions)[1])

    def start_state(self) -> tuple[dict[str, np.ndarray], torch.Tensor]:
        """Copies of the start state every reset writes: the state rows (backend dtype) and its clean observation."""
        return {k: v.copy() for k, v in self._home_rows.items()}, self._home_obs.clone()

    # ---- the action map and one env's noise state (public: the demo recorder and the benches use them) -------
    @property
    def force_scale(self) -> float:
        """Base force acting on the hand in N per unit action.

        `dexteach.sim.actions.force_scale` of ``transition_scale`` times the config's ``base_wrench_gain``.
        """
        return A.force_scale(self.transition_scale) * self.cfg.base_wrench_gain

    @property
    def torque_scale(self) -> float:
        """Base torque acting on the hand in N m per unit action.

        `dexteach.sim.actions.torque_scale` of ``orientation_scale`` times ``base_wrench_gain``.
        """
        return A.torque_scale(self.orientation_scale) * self.cfg.base_wrench_gain

    def apply_actions(self, a: torch.Tensor) -> None:
        """Write actions (N, 52) in [-1, 1] into the engine's controls and base wrenches, without stepping.

        `step` does this after its checks and action noise; a bench uses it to record the engine's input.
        """
        b = self.backend
        hands = a.view(-1, 2, C.HAND_ACTION_DIMS)
        ctrl, xfrc = b.field("ctrl"), b.field("xfrc_applied")
        # `A.unit_to_ctrl` (mid + half x unit) in the backend's dtype (the product promotes), written in place
        if self._ctrl_cols is not None:
            joints = torch.mul(self._act_half.view(2, -1), hands[:, :, A.JOINTS])
            torch.add(self._act_mid.view(2, -1), joints, out=ctrl[:, self._ctrl_cols].view(joints.shape))
        else:
            ctrl[:, self._act_ids] = A.unit_to_ctrl(a[:, self._joint_cols].to(self._dtype), self._act_mid,
                                                    self._act_half)
        base = hands[:, :, : C.BASE_DIMS]  # (N, 2, 6): force, torque
        if self._forearm_rows is not None:
            torch.mul(base, self._wrench_scale, out=xfrc[:, self._forearm_rows])
        else:
            xfrc[:, self._forearm_ids] = base * self._wrench_scale

    @property
    def noise_seed(self) -> int:
        """The seed the noise generator was last seeded with (at construction or by `seed`)."""
        return self._seed

    def held_noise(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Copies of the held observation and action noise, (N, obs_dim) and (N, 52) (zeros where it is off)."""
        return self._noise.obs_held.clone(), self._noise.act_held.clone()

    def rng_state(self) -> torch.Tensor:
        """The noise generator's state, as `get_state` stores it under ``"rng"``."""
        return self._gen.get_state()

    # ---- internals ----------------------------------------------------------------------------------------

    def _read(self, last: torch.Tensor, rows: slice = slice(None)) -> tuple[Quantities, torch.Tensor]:
        """The named quantities and the observation's source row of the current fields of envs ``rows``.

        The row is ``[qpos | qvel | qfrc | sensordata | computed blocks]``: the computed blocks (hand_euler, the
        last actions ``last``, the thesis goal entries) in declaration order, so the observation is one gather.
        """
        b = self.backend
        sensors = b.field("sensordata")[rows]
        n = sensors.shape[0]
        cols = torch.gather(sensors, 1, self._qty_index.expand(n, -1))  # one gather, split into views
        tips, handles = cols[:, _TIPS].view(n, 2, 5, 3), cols[:, _HANDLES].view(n, 2, 3)
        dist = R.fingertip_distance(tips, handles)
        forearms = cols[:, _FOREARM_QUATS].view(n, 2, 4)
        q = Quantities(tips, handles, dist, cols[:, _OBJ_POS], cols[:, _OBJ_QUAT], forearms, {})
        computed = torch.empty(n, self._n_computed, dtype=sensors.dtype, device=sensors.device)
        hands = computed[:, : 2 * (3 + C.HAND_ACTION_DIMS)].view(n, 2, -1)  # per hand: hand_euler, last_actions
        euler = euler_from_axes(cols[:, _FOREARM_AXES], self._euler_weights, out=hands[:, :, :3])
        if self.cfg.euler_frame == "start":  # in (-pi, pi]: 0 at the start pose and continuous around it
            torch.where(euler <= -torch.pi, euler + 2 * torch.pi, euler, out=euler)
        else:  # the reference's absolute angles in [0, 2 pi), seams and gimbal lock included
            torch.remainder(euler, 2 * torch.pi, out=euler)
        hands[:, :, 3:] = last.view(n, 2, -1)
        if self._goal is not None:
            goal = computed[:, hands.shape[1] * hands.shape[2] :]
            goal[:, :7] = self._goal_row
            mul_right(q.obj_quat, self._goal_entry_conj, out=goal[:, 7:])
        qfrc = b.field("qfrc_actuator")[rows] + b.field("qfrc_constraint")[rows]
        row = torch.cat([b.field("qpos")[rows], b.field("qvel")[rows], qfrc, sensors, computed], dim=1)
        q.extra.update(self.extra_quantities(row, q))
        return q, row

    def _observe(self, row: torch.Tensor) -> torch.Tensor:
        obs = self._observe_clean(row)
        if self._noise.on["obs"]:
            obs += self._noise.obs_now()
        return obs

    def _reset_obs(self) -> torch.Tensor:
        """Observation right after a reset (N, obs_dim): the cached start observation plus each env's noise."""
        if self._noise.on["obs"]:
            return self._home_reset + self._noise.obs_now()
        return self._home_reset

    def _observe_clean(self, row: torch.Tensor) -> torch.Tensor:
        """The observation (n, obs_dim) of source rows from `_read`, without noise (in `obs_frame`: all N rows)."""
        obs = torch.gather(row, 1, self._obs_index.expand(row.shape[0], -1))
        obs = (obs.mul_(self._obs_scale).add_(self._obs_offset)).float()
        if self._grid is not None:
            obs += self._grid
        return obs.clamp_(-self.cfg.clip_obs, self.cfg.clip_obs)

    def _stable(self, row: torch.Tensor, time_min: torch.Tensor) -> torch.Tensor:
        """(N,) bool: the engine did not rewind time (see `_step`) and the velocities did not explode."""
        qvel = row[:, self._nq : self._nq + self._nv]
        calm = torch.linalg.vector_norm(qvel, ord=torch.inf, dim=1) <= self.cfg.explode_qvel  # false for NaN
        return calm.logical_and_(self.backend.field("time") >= time_min)

    def _reset_envs(self, ids: torch.Tensor, done: torch.Tensor) -> None:
        # the start state is always the same: write its rows instead of asking the engine to reset
        self.backend.write_rows(ids, self._home_rows)
        self.episode_step.masked_fill_(done, 0)
        self.last_actions.masked_fill_(done[:, None], 0.0)

    def noise_scale(self) -> float:
        """Isaac's schedule factor of the ``gaussian`` noise now (1 for the other kinds; `TableINoise.scale`)."""
        return self._noise.scale(self.global_step)

    # ---- introspection --------------------------------------------------------------------------------------
    def obs_slice(self, name: str) -> slice:
        """The observation columns of a named block, e.g. ``env.obs_slice("right/joint_pos")``."""
        for s in self.obs_plan.slices:
            if s.name == name:
                return slice(s.start, s.stop)
        raise KeyError(f"no observation block {name!r}; blocks: {[s.name for s in self.obs_plan.slices]}")

    def render_data(self, env: int = 0) -> mujoco.MjData:
        """One env's MjData with derived fields, for rendering."""
        return self.backend.data(env)
