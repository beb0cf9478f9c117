"""The recording loop shared by live tracking devices and synthetic teachers (thesis Appendix A, Fig. A.1).

One control step (60 Hz) of `Recorder.step`:

1. take the newest hand frame (a `Sampler` over a live `HandSource`, or a teacher's ``frame(view, step)``);
   a hand that is missing, stale or invalid *holds its last targets* (never a zero pose) and is flagged;
2. retarget the fingers (Table A.1 or the signed retargeter) -> 20 joint targets -> unit [-1, 1];
3. map the palm pose into the sim with the `Calibration` captured on the hand's first valid frame (that palm
   maps to the sim hand's start pose; afterwards the tracking deltas Delta X = X_t - X_0 follow, rotated into the
   world by ``Calibration.rot``), and run the base PD (Table A.2) from the current hand pose to that target;
4. compose the 52-d action, step the sim and record obs, action (= raw action: filters run later), the flat
   sim state (`StateCodec`, for exact replay), the raw frame, reward, success and the subtask label (0 until
   the reach predicate first holds or the user marks the next subtask, then 1).

Execution noise (DART, Laskey et al. 2017; ``Recorder(execution_noise=SIGMA)``, ``demos synth
--execution-noise``): the sim executes ``clip(a + N(0, SIGMA^2), -1, 1)`` while the file stores the teacher's
clean ``a``. A closed-loop teacher then corrects from the states the noise pushed it to, so the demos cover the
neighbourhood of its path with the actions that lead back to it, which is what a clone needs once its own errors
push it off the path. The noise has its own RNG, seeded from the demo's seed (`execution_noise_rng`), so a
recording is reproducible and state replay (`dexteach.demos.replay`) regenerates the executed actions. Live
recording (`dexteach.demos.session`) never adds it: a person perceives and corrects only what they see on the
screen, so noise they do not see teaches no correction; a later option could inject it there.

The live-use shell (keys, success prompt, viewer) is `dexteach.demos.session`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from dexteach.checks import Bound, check_value
from dexteach.demos.dataset import DemoDataset, git_commit
from dexteach.demos.episode import Episode, EpisodeBuilder
from dexteach.demos.hand import SIDES, HandFrame, HandPose
from dexteach.demos.joints import SIM_JOINTS, compose_action
from dexteach.demos.pd import BasePD, PDConfig
from dexteach.demos.quat import quat_conj, quat_mul
from dexteach.demos.retarget import Retargeter, make_retargeter
from dexteach.errors import DexteachError

if TYPE_CHECKING:
    from dexteach.tasks.base import BimanualTask

RATE_HZ = 60.0
#: Our tracking frame -> sim world: the teacher stands at +x looking towards -x (a half turn about z), so the
#: teacher's right hand (tracking -y) drives the sim's right hand (world +y).
TRACKING_TO_SIM = np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]])


# ---- sim state of env 0 as one flat vector --------------------------------------------------------------------
class StateCodec:
    """Flattens everything that determines env 0's next step into one float64 vector, and back.

    Layout: every backend state field (qpos, qvel, act, ctrl, qacc_warmstart, xfrc_applied, qfrc_applied, time),
    then last_actions (52), episode_step, global_step and, when the task has noise, its held obs/action noise.
    """

    def __init__(self, task: BimanualTask):
        phys = task.backend.get_state()
        self.fields = [(k, v.shape[1:]) for k, v in phys.items()]
        self.noise = task.cfg.noise_on("obs") or task.cfg.noise_on("action")
        self.obs_dim, self.action_dim = task.obs_dim, task.action_dim
        self.size = self.flatten(task).size
        self.physics_size = sum(int(np.prod(shape)) if shape else 1 for _, shape in self.fields)
        self.episode_step_index = self.physics_size + self.action_dim  # where the episode clock sits

    def from_env_state(self, state: dict[str, Any], row: int) -> np.ndarray:
        """The flat state of env ``row`` of a batched ``get_state``-like dict of numpy arrays.

        ``state``: ``physics.<field>`` (N, ...) arrays plus ``last_actions``, ``episode_step``, ``global_step``
        and, for a task with noise, ``obs_noise`` / ``act_noise`` (the states file of a waiting run).
        """
        try:
            parts = [np.asarray(state[f"physics.{k}"][row], np.float64).ravel() for k, _ in self.fields]
            parts += [np.asarray(state["last_actions"][row], np.float64).ravel(),
                      np.array([float(state["episode_step"][row]), float(np.asarray(state["global_step"]))])]
            if self.noise:
                parts += [np.asarray(state["obs_noise"][row], np.float64).ravel(),
                          np.asarray(state["act_noise"][row], np.float64).ravel()]
        except (KeyError, IndexError) as exc:
            raise DexteachError(f"saved state lacks {exc} (not a state of this task?)") from None
        vec = np.concatenate(parts)
        if vec.size != self.size:
            raise DexteachError(f"saved state has {vec.size} values, this task's state has {self.size}")
        return vec

    def flatten(self, task: BimanualTask, env: int = 0) -> np.ndarray:
        """(S,) float64 state of env ``env``."""
        phys = task.backend.get_state()
        parts = [np.asarray(phys[k][env], np.float64).ravel() for k, _ in self.fields]
        parts += [task.last_actions[env].double().cpu().numpy(),
                  np.array([float(task.episode_step[env]), float(task.global_step)])]
        if self.noise:
            obs_noise, act_noise = task.held_noise()
            parts += [obs_noise[env].double().cpu().numpy(), act_noise[env].double().cpu().numpy()]
        return np.concatenate(parts)

    def unflatten(self, vec: np.ndarray) -> dict[str, Any]:
        """The inverse of `flatten`: physics fields with a leading env axis of 1, plus the counters."""
        vec = np.asarray(vec, np.float64)
        if vec.shape != (self.size,):
            raise DexteachError(f"sim state has {vec.size} values, this task's state has {self.size}")
        out: dict[str, Any] = {"physics": {}}
        i = 0
        for k, shape in self.fields:
            n = int(np.prod(shape)) if shape else 1
            out["physics"][k] = vec[i:i + n].reshape(1, *shape).copy()
            i += n
        out["last_actions"] = vec[i:i + self.action_dim].copy()
        i += self.action_dim
        out["episode_step"], out["global_step"] = int(vec[i]), int(vec[i + 1])
        i += 2
        if self.noise:
            out["obs_noise"] = vec[i:i + self.obs_dim].copy()
            out["act_noise"] = vec[i + self.obs_dim:i + self.obs_dim + self.action_dim].copy()
        return out

    def restore(self, task: BimanualTask, vec: np.ndarray, obs: np.ndarray | None = None) -> None:
        """Write a flat state back into a 1-env task (through `BimanualTask.set_state`); the RNG is kept.

        ``obs``: the observation recorded with that state (its force entries come from the step that led there,
        which a restore cannot recompute); without it the observation is recomputed from the state.
        """
        import torch

        if task.num_envs != 1:
            raise DexteachError("state restore needs a 1-env task")
        s = self.unflatten(vec)
        f32 = lambda a: torch.as_tensor(a, dtype=torch.float32).view(1, -1)  # noqa: E731
        extra = {} if obs is None else {"obs": f32(obs)}
        obs_noise, act_noise = (f32(s["obs_noise"]), f32(s["act_noise"])) if self.noise else task.held_noise()
        task.set_state({**extra,
            "physics": s["physics"],
            "episode_step": torch.tensor([s["episode_step"]], dtype=torch.long),
            "global_step": s["global_step"],
            "last_actions": f32(s["last_actions"]),
            "obs_noise": obs_noise,
            "act_noise": act_noise,
            "rng": task.rng_state(),
        })


# ---- execution noise (DART) -------------------------------------------------------------------------------------
MAX_EXECUTION_NOISE = 2.0
"""Largest execution-noise scale: the action range is [-1, 1], so beyond 2 the executed action is mostly
clipped noise."""
_EXECUTION_NOISE_STREAM = 0xDA27  # keeps the noise stream apart from the teachers' and action noise's RNGs


def check_execution_noise(sigma: float, key: str = "execution_noise") -> float:
    """``sigma`` as a float in [0, `MAX_EXECUTION_NOISE`]; one-line `DexteachError` otherwise (NaN, inf, < 0)."""
    return check_value(key, sigma, float, Bound(0.0, MAX_EXECUTION_NOISE), {})


def execution_noise_rng(seed: int | None) -> np.random.Generator:
    """The execution-noise RNG of the demo with this seed (one stream per demo, so --append continues a run)."""
    if seed is None:
        raise DexteachError("execution noise needs the demo's seed (its noise must be reproducible)")
    return np.random.default_rng([int(seed), _EXECUTION_NOISE_STREAM])


def executed_action(action: np.ndarray, rng: np.random.Generator, sigma: float) -> np.ndarray:
    """``clip(a + N(0, sigma^2), -1, 1)``, one draw from ``rng`` per step.

    ``a`` is rounded to float32 first, as the file stores it, so replaying the stored action with the same RNG
    gives the same executed action bit for bit.
    """
    a = np.asarray(action, np.float32).astype(np.float64)
    return np.clip(a + rng.normal(0.0, sigma, a.shape), -1.0, 1.0)


def pd_for_task(task: BimanualTask, derivative_loop_gain: float = 0.5, rate_hz: float = RATE_HZ) -> PDConfig:
    """Table A.2 gains with saturation scales matched to ``task``'s base force / torque scaling.

    The hand bases are heavily damped, so within one 60 Hz step a base reaches its terminal velocity
    ``G * a`` (G = unit force / linear damping, and likewise for rotation). The derivative term then feeds the
    base velocity straight back with loop gain ``Kd * G / scale``; above 1 the loop oscillates bang-bang (what
    the fixed default scale of 100 does here). We pick ``scale = Kd * G / derivative_loop_gain``. The unit
    force and torque are the task's own (`BimanualTask.force_scale`, ``torque_scale``: a sixth under
    ``physics=reference``), and so is the damping (its config's ``base_linear_damping`` / ``base_angular_damping``).
    """
    from dexteach.sim.rig import base_dynamics

    dyn, c = base_dynamics(), PDConfig(rate_hz=rate_hz)
    g_pos = task.force_scale / (task.cfg.base_linear_damping * dyn.mass)  # m/s per unit action
    g_rot = task.torque_scale / (task.cfg.base_angular_damping * dyn.rot_inertia)  # rad/s per unit action
    c.pos_scale = c.kd_pos * g_pos / derivative_loop_gain
    c.rot_scale = c.kd_rot * g_rot / derivative_loop_gain
    return c


@dataclass
class StartState:
    """A state to start a demo from.

    The flat `StateCodec` state, the observation recorded with it (if known) and where it came from.
    """

    state: np.ndarray
    obs: np.ndarray | None = None
    label: str = ""


# ---- what a person watching the screen sees -------------------------------------------------------------------
class SceneView:
    """Read-only access to env 0's sensors (world frame), for the PD and for closed-loop synthetic teachers."""

    def __init__(self, task: BimanualTask):
        from dexteach.sim import constants as C

        self.task, self.C = task, C
        self._adr = {task.model.sensor(i).name: (int(task.model.sensor(i).adr[0]), int(task.model.sensor(i).dim[0]))
                     for i in range(task.model.nsensor)}

    def sensor(self, name: str) -> np.ndarray:
        """A sensor's current value (copy)."""
        a, n = self._adr[name]
        return self.task.backend.field("sensordata")[0, a:a + n].double().numpy().copy()

    def hand_pos(self, hand: str) -> np.ndarray:
        """(3,) the hand-centre site (the point the base PD controls)."""
        return self.sensor(f"{self.C.name(hand, 'hand_center')}_pos")

    def hand_quat(self, hand: str) -> np.ndarray:
        """(4,) forearm orientation (wxyz)."""
        return self.sensor(f"{self.C.name(hand, 'forearm')}_quat")

    def tips(self, hand: str) -> np.ndarray:
        """(5, 3) fingertip positions (ff, mf, rf, lf, th)."""
        return np.stack([self.sensor(f"{self.C.name(hand, f'fingertip_{f}')}_pos") for f in self.C.FINGERS])

    def handle(self, i: int) -> np.ndarray:
        """(3,) handle point ``i`` (0 = right hand's, 1 = left hand's)."""
        return self.sensor(f"{self.task.handle_sites[i]}_pos")

    def qpos(self, joint: str) -> float:
        """The first qpos entry of a named joint."""
        m = self.task.model
        return float(self.task.backend.field("qpos")[0, m.jnt_qposadr[m.joint(joint).id]])


# ---- calibration: tracking palm -> sim PD target ------------------------------------------------------------------
@dataclass
class Calibration:
    """Per hand, the first valid palm (tracking) and the sim hand's pose at that moment; deltas follow."""

    rot: np.ndarray = field(default_factory=lambda: TRACKING_TO_SIM.copy())
    scale: float = 1.0
    track: dict[str, np.ndarray] = field(default_factory=dict)  # side -> palm (7,) at calibration
    sim: dict[str, np.ndarray] = field(default_factory=dict)  # side -> (pos 3, quat 4) of the sim hand

    def ready(self, side: str) -> bool:
        """Whether ``side`` has been calibrated."""
        return side in self.track

    def capture(self, side: str, palm: np.ndarray, sim_pos: np.ndarray, sim_quat: np.ndarray) -> None:
        """Anchor ``side``: this tracking palm corresponds to the sim hand's current pose."""
        self.track[side] = np.asarray(palm, float).copy()
        self.sim[side] = np.concatenate([sim_pos, sim_quat]).astype(float)

    def target(self, side: str, palm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sim target (pos (3,), quat (4,)) for a tracking palm (7,) of a calibrated hand."""
        p0, s0 = self.track[side], self.sim[side]
        pos = s0[:3] + self.scale * self.rot @ (np.asarray(palm[:3], float) - p0[:3])
        delta = quat_mul(palm[3:], quat_conj(p0[3:]))  # rotation since calibration, tracking frame
        delta = np.concatenate([delta[:1], self.rot @ delta[1:]])  # the same rotation in the world frame
        return pos, quat_mul(delta, s0[3:])

    def to_dict(self) -> dict:
        """JSON-able (stored in each episode's ``extra``)."""
        return {"rot": self.rot.tolist(), "scale": self.scale,
                "track": {k: v.tolist() for k, v in self.track.items()},
                "sim": {k: v.tolist() for k, v in self.sim.items()}}


class FrameFn(Protocol):
    """A frame producer: ``fn(view, step) -> HandFrame | None`` (None = nothing tracked this step)."""

    def __call__(self, view: SceneView, step: int) -> HandFrame | None: ...


def sampler_frames(sampler) -> FrameFn:
    """Wrap a `Sampler` (live device at 60 Hz) as a `FrameFn`."""
    return lambda view, step: sampler.sample()


@dataclass
class StepResult:
    """What one recorder step produced."""

    obs: np.ndarray
    reward: float
    done: bool
    success: bool
    reached: bool
    tracking: np.ndarray  # (2,) bool: hand freshly tracked this step
    goal: bool = False  # what is being recorded is done: success, or the reach predicate for a reach demo


class Recorder:
    """Records one episode at a time from a 1-env task; see the module docstring.

    ``execution_noise``: DART noise scale (module docstring); > 0 needs the demo's seed at `begin`.
    """

    def __init__(self, task: BimanualTask, retargeter: Retargeter | str = "thesis", pd: PDConfig | None = None,
                 calibration_rot: np.ndarray | None = None, max_steps: int | None = None,
                 execution_noise: float = 0.0):
        if task.num_envs != 1:
            raise DexteachError(f"recording needs a 1-env task, got {task.num_envs} envs")
        self.task = task
        self.execution_noise = check_execution_noise(execution_noise)
        self.noise_rng: np.random.Generator | None = None
        self.retargeter = make_retargeter(retargeter) if isinstance(retargeter, str) else retargeter
        self.pd_config = pd or pd_for_task(task)
        self.pd = BasePD(self.pd_config)
        self.codec = StateCodec(task)
        self.view = SceneView(task)
        self.calibration_rot = TRACKING_TO_SIM if calibration_rot is None else np.asarray(calibration_rot, float)
        self.max_steps = int(max_steps or task.max_episode_steps)
        self.builder: EpisodeBuilder | None = None
        self.fixed_subtask: int | None = None

    # ---- episode lifecycle
    def begin(self, start_state: StartState | np.ndarray | None = None, subtask: int | None = None,
              restart_clock: bool = True, seed: int | None = None) -> np.ndarray:
        """Reset the sim and the per-episode state; returns obs0.

        ``start_state``: a flat state (`StateCodec`) to start from instead of the reset state (``restart_clock``
        sets its episode step to 0, so the demo gets a whole episode). ``subtask``: record only that subtask:
        every step gets its label and `StepResult.goal` reports that subtask's predicate (reach: the reach
        predicate; any later one: the task's success). ``seed``: the demo's seed (seeds its execution noise).
        """
        self.noise_rng = execution_noise_rng(seed) if self.execution_noise > 0 else None
        obs = self.task.reset()[0].numpy()
        if start_state is not None:
            start = start_state if isinstance(start_state, StartState) else StartState(np.asarray(start_state))
            vec = np.array(start.state, np.float64)
            if restart_clock:
                vec[self.codec.episode_step_index] = 0.0
            self.codec.restore(self.task, vec, start.obs)
            obs = self.task.observation()[0].numpy()
        self.fixed_subtask = subtask
        self.pd.reset()
        self.cal = Calibration(rot=self.calibration_rot.copy())
        self.targets = np.zeros((2, len(SIM_JOINTS)))  # joint targets held until a hand is first seen
        self.pd_target: list[tuple[np.ndarray, np.ndarray] | None] = [None, None]
        self._last_pose: list[HandPose | None] = [None, None]
        self.subtask = 0 if subtask is None else int(subtask)
        self.lost_steps = np.zeros(2, int)
        self.builder = EpisodeBuilder(obs, self.codec.flatten(self.task))
        self.t0 = time.monotonic()
        return obs

    def mark_next_subtask(self) -> None:
        """The user says: the next subtask starts now (ignored when recording one subtask)."""
        if self.fixed_subtask is None:
            self.subtask = 1

    def _hands(self, frame: HandFrame | None) -> tuple[HandFrame, np.ndarray]:
        """Per hand: the fresh pose, else the held copy of the last one (flagged); and (2,) fresh flags."""
        out, fresh = {}, np.zeros(2, bool)
        for h, side in enumerate(SIDES):
            pose = None if frame is None else frame.hand(side)
            if pose is not None and not pose.stale and pose.valid.any() and np.isfinite(pose.palm).all():
                self._last_pose[h], fresh[h] = pose, True
                out[side] = pose
            else:
                out[side] = None if self._last_pose[h] is None else self._last_pose[h].held()
        stamp = time.monotonic() if frame is None else frame.timestamp
        return HandFrame(stamp, out["right"], out["left"], "" if frame is None else frame.source), fresh

    def action(self, frame: HandFrame | None) -> tuple[np.ndarray, HandFrame, np.ndarray]:
        """The 52-d action for this frame (updates holds, calibration and the PD); also the stored frame."""
        stored, fresh = self._hands(frame)
        cur_pos = np.stack([self.view.hand_pos(s) for s in SIDES])
        cur_quat = np.stack([self.view.hand_quat(s) for s in SIDES])
        for h, side in enumerate(SIDES):
            if not fresh[h]:
                self.lost_steps[h] += 1
                continue
            pose = stored.hand(side)
            t, _ = self.retargeter(pose)
            self.targets[h] = t
            if not self.cal.ready(side):
                self.cal.capture(side, pose.palm, cur_pos[h], cur_quat[h])
            self.pd_target[h] = self.cal.target(side, pose.palm)
        tgt_pos = np.stack([cur_pos[h] if p is None else p[0] for h, p in enumerate(self.pd_target)])
        tgt_quat = np.stack([cur_quat[h] if p is None else p[1] for h, p in enumerate(self.pd_target)])
        base = self.pd(tgt_pos, tgt_quat, cur_pos, cur_quat)
        return compose_action(base, self.targets), stored, fresh

    def step(self, frame: HandFrame | None) -> StepResult:
        """One control step from one frame; appends to the current episode."""
        import torch

        if self.builder is None:
            raise DexteachError("Recorder.step before begin()")
        action, stored, fresh = self.action(frame)
        sent = action if self.noise_rng is None else executed_action(action, self.noise_rng, self.execution_noise)
        obs, rew, term, trunc, info = self.task.step(torch.as_tensor(sent, dtype=torch.float32)[None])
        done = bool(term[0] or trunc[0])
        next_obs = (info["final_obs"] if done else obs)[0].numpy()
        reached = bool(info["subtask_done"][0])
        if reached and self.fixed_subtask is None:
            self.subtask = 1
        success = bool(info["success"][0])
        goal = reached if self.fixed_subtask == 0 else success
        self.builder.add_step(action, next_obs, float(rew[0]), bool(term[0]), bool(trunc[0]),
                              next_state=self.codec.flatten(self.task), action_raw=action, success=success,
                              subtask=self.subtask, hand_frame=stored, timestamp=len(self.builder) / RATE_HZ)
        return StepResult(next_obs, float(rew[0]), done or len(self.builder) >= self.max_steps, success, reached,
                          fresh, goal)

    def finish(self, succeeded: bool | None = None, **attrs) -> Episode:
        """Close the episode (``succeeded`` default: success at any step)."""
        if self.builder is None or not len(self.builder):
            raise DexteachError("no steps recorded in this episode")
        b, self.builder = self.builder, None
        ep = b.finish(succeeded=False, **attrs)
        ep.succeeded = bool(ep.success.any()) if succeeded is None else bool(succeeded)
        ep.extra = {**ep.extra, "calibration": self.cal.to_dict(), "lost_steps": self.lost_steps.tolist(),
                    "final_state_is_reset": bool(ep.terminations[-1] or ep.truncations[-1]),
                    "wall_s": round(time.monotonic() - self.t0, 3)}
        return ep


def record_episode(recorder: Recorder, frames: FrameFn, *, seed: int | None = None, teacher: str = "",
                   source: str = "", realtime: bool = False, max_steps: int | None = None,
                   on_step: Callable[[Recorder, StepResult], str | None] | None = None,
                   start_state: StartState | np.ndarray | None = None, subtask: int | None = None,
                   hold_steps: int | None = None) -> Episode | None:
    """Run one episode: ``frames(view, step)`` each step until done / ``max_steps`` / ``on_step`` says stop.

    ``on_step`` may return ``"stop"`` (end, keep), ``"discard"`` (end, drop: returns None) or ``"next"``
    (mark the next subtask). ``realtime`` paces the loop at 60 Hz (live devices). ``start_state`` / ``subtask``:
    see `Recorder.begin`. ``hold_steps``: end the episode this many steps after the goal first holds (success,
    or reach for a reach demo), as a person stops once the task is done; None: never stop on the goal.
    """
    recorder.begin(start_state, subtask, seed=seed)
    limit = int(max_steps or recorder.max_steps)
    period, next_tick = 1.0 / RATE_HZ, time.monotonic()
    goal_step: int | None = None
    for step in range(limit):
        res = recorder.step(frames(recorder.view, step))
        if res.goal and goal_step is None:
            goal_step = step
        if hold_steps is not None and goal_step is not None and step - goal_step >= hold_steps:
            break
        cmd = on_step(recorder, res) if on_step else None
        if cmd == "next":
            recorder.mark_next_subtask()
        if cmd == "discard":
            recorder.builder = None
            return None
        if res.done or cmd == "stop":
            break
        if realtime:
            next_tick += period
            time.sleep(max(0.0, next_tick - time.monotonic()))
    return recorder.finish(seed=seed, teacher=teacher, source=source)


def make_dataset(task: BimanualTask, episodes: list[Episode], retargeter: Retargeter, env_overrides: dict | None = None,
                 extra_config: dict | None = None) -> DemoDataset:
    """Wrap episodes with the metadata every demo file carries.

    Task name, the full task configuration of ``task`` (``dataclasses.asdict``, so a run can tell which reward,
    layout and noise the stored rewards and observations come from), the ``--env`` overrides, retargeter, git
    commit and state size.
    """
    cfg = {"env_overrides": dict(env_overrides or {}), "rate_hz": RATE_HZ, "state_size": StateCodec(task).size,
           **(extra_config or {})}
    return DemoDataset(episodes, task.name, task.subtasks, cfg, retargeter.name,
                       git_commit(Path(__file__).parent), obs_dim=task.obs_dim, action_dim=task.action_dim,
                       task_config=task_config_dict(task))


def task_config_dict(task: BimanualTask) -> dict:
    """``dataclasses.asdict`` of a task's configuration (JSON-able: tuples become lists in the file)."""
    import dataclasses

    return dataclasses.asdict(task.cfg)


def record_policy_episode(task: BimanualTask, policy: Callable[[Any], Any], action_noise: float = 0.0, seed: int = 0,
                          max_steps: int | None = None, teacher: str = "expert",
                          execution_noise: float = 0.0) -> Episode:
    """One demo from a policy (``policy(obs (1, D) tensor) -> (1, 52)``), optionally with action noise.

    Gaussian noise of scale ``action_noise`` (the thesis's tau'_sa = pi*(s) + a_n) is part of the stored action;
    ``execution_noise`` (DART, module docstring) is executed but not stored, so the policy's next action is its
    correction. No hand frames (NaN, invalid).
    """
    import torch

    codec = StateCodec(task)
    rng = np.random.default_rng(seed)
    sigma = check_execution_noise(execution_noise)
    noise_rng = execution_noise_rng(seed) if sigma > 0 else None
    obs = task.reset()
    b = EpisodeBuilder(obs[0].numpy(), codec.flatten(task))
    subtask = 0
    for _ in range(int(max_steps or task.max_episode_steps)):
        with torch.inference_mode():
            a = policy(obs)[0].double().cpu().numpy()
        if action_noise > 0:
            a = a + rng.normal(0.0, action_noise, a.shape)
        a = np.clip(a, -1.0, 1.0)
        sent = a if noise_rng is None else executed_action(a, noise_rng, sigma)
        obs, rew, term, trunc, info = task.step(torch.as_tensor(sent, dtype=torch.float32)[None])
        done = bool(term[0] or trunc[0])
        subtask = 1 if bool(info["subtask_done"][0]) else subtask
        b.add_step(a, (info["final_obs"] if done else obs)[0].numpy(), float(rew[0]), bool(term[0]),
                   bool(trunc[0]), next_state=codec.flatten(task), success=bool(info["success"][0]),
                   subtask=subtask, timestamp=len(b) / RATE_HZ)
        if done:
            break
    ep = b.finish(teacher=teacher, source="policy", seed=seed)
    ep.succeeded = bool(ep.success[-1])  # at the episode end, as eval and the training metrics count success
    ep.extra = {"action_noise": action_noise, "final_state_is_reset": bool(ep.terminations[-1] or ep.truncations[-1])}
    return ep
