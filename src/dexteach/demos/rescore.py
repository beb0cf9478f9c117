"""Re-score stored demonstrations under a run's task configuration (observations, rewards, success).

Demos are recorded under one task configuration (kept in the file's metadata, ``task_config``); a run may use
another reward (``reward=bidexhands``) or observation layout (``obs_layout=thesis``). Observations, rewards and
success are functions of the simulator state, and every demo stores the full state of every step, so they are
recomputed rather than trusted: the task is built under the run's configuration (noise off: noise is the
run's randomisation, not part of a score) with one env per step, env t gets stored state t, and one batched
``step`` with the stored actions gives obs_{t+1}, r_t and success_t exactly as a rollout would (demos recorded
with DART execution noise store the clean action: the executed one is regenerated from the demo's seed, as
state replay does). The state
each env reaches is compared with stored state t+1, so a changed rig or scene is refused, not mis-scored.

Files written before the full configuration was stored are taken to use the task's defaults (plus the
overrides older files kept under ``config["task_config"]``), and `recorded_task_config` says so.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dexteach.demos.dataset import DemoDataset
from dexteach.demos.record import StateCodec, check_execution_noise, executed_action, execution_noise_rng
from dexteach.errors import DexteachError
from dexteach.tasks import PRESETS, TASKS, BimanualTask, build_config
from dexteach.tasks.config import TaskConfig, predating_overrides, stored_config

#: Config fields that change only what is computed from a state (or the run's randomisation), never the physics.
SCORING_KEYS = frozenset({"reward", "obs_layout", "clip_obs", "max_episode_steps", "explode_qvel", "nthread",
                          "current_sensors"})
#: Largest batch of steps simulated at once (memory stays that of a small training run).
CHUNK = 64
#: Largest |difference| between the replayed and the stored next state (qpos, qvel) still called the same physics.
STATE_TOL = 1e-6


def _is_scoring(key: str) -> bool:
    return key in SCORING_KEYS or "noise" in key


def run_task_config(task: str, env_kwargs: dict[str, Any]) -> TaskConfig:
    """The `TaskConfig` a run's ``env_kwargs`` (preset, backend, overrides: `make_vec`'s arguments) give."""
    if task not in TASKS:
        raise DexteachError(f"unknown task {task!r}")
    kw = {k: v for k, v in env_kwargs.items() if k not in ("preset", "backend")}
    return build_config(TASKS[task].config_type, {**PRESETS[env_kwargs.get("preset", "default")], **kw})


def recorded_task_config(dataset: DemoDataset, path: str | Path | None = None) -> tuple[dict[str, Any], str]:
    """(the full task config the demos were recorded under, "" or a note saying it was assumed)."""
    cls = TASKS[dataset.task]
    full = getattr(dataset, "task_config", None)
    if not full and path is not None:
        full = stored_config(_file_task_config(Path(path)), cls.config_type)
    if full:
        return dict(full), ""
    legacy = dict((dataset.config or {}).get("task_config") or {})
    if "timestep" in legacy:  # a full config kept under config["task_config"]
        return dataclasses.asdict(build_config(cls.config_type, stored_config(legacy, cls.config_type))), ""
    cfg = dataclasses.asdict(build_config(cls.config_type, predating_overrides(cls.config_type, legacy)))
    extra = f" plus its stored overrides {legacy}" if legacy else ""
    return cfg, (f"the demo file stores no task configuration (an older file): assuming {dataset.task}'s defaults "
                 f"before 2026-12-23{extra}")


def _file_task_config(path: Path) -> dict[str, Any] | None:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            meta = json.loads(f.attrs["dexteach"])
    except (OSError, KeyError, ValueError, TypeError):
        return None
    return meta.get("task_config") if isinstance(meta, dict) else None


def scoring_differs(recorded: dict[str, Any], run: TaskConfig) -> list[str]:
    """Names of the scoring fields (reward, layout, ...) where the run differs from the recording."""
    now = _plain(dataclasses.asdict(run))
    rec = _plain(recorded)
    return sorted(k for k in now if _is_scoring(k) and "noise" not in k and k in rec and rec[k] != now[k])


def check_same_physics(recorded: dict[str, Any], run: TaskConfig, where: str = "the demos") -> None:
    """Refuse (one line) when a physics field (variant, timestep, solver, ...) differs between recording and run."""
    now, rec = _plain(dataclasses.asdict(run)), _plain(recorded)
    diff = [k for k in now if k in rec and not _is_scoring(k) and rec[k] != now[k]]
    if diff:
        parts = ", ".join(f"{k}={rec[k]!r} there, {now[k]!r} here" for k in diff)
        raise DexteachError(f"{where} were recorded with other physics ({parts}): their states cannot be "
                            f"rescored; record demos under this configuration")


def _plain(d: dict[str, Any]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def rescore(dataset: DemoDataset, run: TaskConfig, where: str = "the demos") -> DemoDataset:
    """``dataset`` with obs, rewards and success recomputed under ``run`` (see the module docstring).

    Raises a one-line `DexteachError` when the episodes have no stored states or the physics differs.
    """
    cls = TASKS[dataset.task]
    cfg = dataclasses.replace(run, **{f.name: f.default for f in dataclasses.fields(run)
                                      if "noise" in f.name and f.default is not dataclasses.MISSING})
    longest = max((ep.num_steps for ep in dataset.episodes), default=0)
    if longest == 0:
        return dataset
    task = cls(min(CHUNK, longest), seed=0, config=cfg, backend="c")
    codec = StateCodec(task)
    sigma = check_execution_noise(float((dataset.config or {}).get("execution_noise", 0.0)))
    episodes = [_rescore_episode(task, codec, ep, i, where, sigma) for i, ep in enumerate(dataset.episodes)]
    out = dataset.select(list(range(dataset.num_episodes)))
    out.episodes = episodes
    out.obs_dim = task.obs_dim
    out.config = {**(dataset.config or {}), "rescored_under": _plain(dataclasses.asdict(run))}
    if hasattr(out, "task_config"):
        out.task_config = dataclasses.asdict(run)
    return out


def _decode(codec: StateCodec, rows: np.ndarray) -> dict[str, Any]:
    """`StateCodec.unflatten` over many (S,) rows at once: physics fields (R, ...), last_actions, episode_step."""
    out: dict[str, Any] = {"physics": {}}
    i = 0
    for k, shape in codec.fields:
        n = int(np.prod(shape)) if shape else 1
        out["physics"][k] = rows[:, i:i + n].reshape(len(rows), *shape).copy()
        i += n
    out["last_actions"] = rows[:, i:i + codec.action_dim]
    out["episode_step"] = rows[:, i + codec.action_dim].astype(np.int64)
    return out


def _sent_actions(ep, sigma: float) -> np.ndarray:
    """The actions the recording sent to the sim: the stored raw ones, plus DART execution noise.

    With noise, the demo's draws are regenerated from its seed (`dexteach.demos.record.executed_action`).
    """
    raw = np.asarray(ep.actions_raw)
    if sigma <= 0:
        return raw
    rng = execution_noise_rng(ep.seed)
    return np.stack([executed_action(a, rng, sigma) for a in raw]) if len(raw) else raw


def _rescore_episode(task: BimanualTask, codec: StateCodec, ep, index: int, where: str, sigma: float = 0.0):
    t_len, n = ep.num_steps, task.num_envs
    sent = _sent_actions(ep, sigma)
    states = np.asarray(ep.states, np.float64)
    if states.ndim != 2 or states.shape[1] == 0:
        raise DexteachError(f"{where}: episode {index} stores no simulator states, so it cannot be rescored "
                            f"under this run's configuration")
    noise_tail = ep.obs.shape[1] + ep.actions.shape[1]  # recorded with noise on: held noise follows the state
    if states.shape[1] == codec.size + noise_tail:
        states = states[:, :codec.size]
    if states.shape[1] != codec.size:
        raise DexteachError(f"{where}: episode {index} stores states of {states.shape[1]} values, this task's "
                            f"state has {codec.size}: the rig or scene differs, so its states cannot be rescored")
    obs = np.zeros((t_len + 1, task.obs_dim), np.float32)
    rewards = np.zeros(t_len, np.float32)
    success = np.zeros(t_len, bool)
    done_stored = np.asarray(ep.terminations) | np.asarray(ep.truncations)
    for a in range(0, t_len, n):
        k = min(n, t_len - a)
        rows = np.minimum(np.arange(a, a + n), t_len - 1)  # pad the last chunk with its final step
        dec = _decode(codec, states[rows])
        task.set_state({
            "physics": dec["physics"],
            "episode_step": torch.as_tensor(dec["episode_step"]),
            "global_step": 1,  # not a noise-redraw step (noise is off anyway)
            "last_actions": torch.as_tensor(dec["last_actions"], dtype=torch.float32),
            "obs_noise": torch.zeros(n, task.obs_dim),
            "act_noise": torch.zeros(n, task.action_dim),
            "rng": torch.Generator().get_state(),
        })
        if a == 0:
            obs[0] = task.observation()[0].numpy()
        act = torch.as_tensor(sent[rows], dtype=torch.float32)
        with torch.inference_mode():
            _, rew, term, trunc, info = task.step(act)
        obs[a + 1:a + 1 + k] = info["final_obs"][:k].numpy()
        rewards[a:a + k] = rew[:k].numpy()
        success[a:a + k] = info["success"][:k].numpy()
        # the physics check: where neither the recording nor this step ended the episode, the state reached
        # must be the stored next state
        check = ~(term | trunc).numpy()[:k] & ~done_stored[a:a + k]
        if check.any():
            phys, nxt = task.get_state()["physics"], _decode(codec, states[a + 1:a + 1 + k])["physics"]
            err = max(float(np.max(np.abs(phys[f][:k][check] - nxt[f][check]))) for f in ("qpos", "qvel"))
            if not err <= STATE_TOL:
                raise DexteachError(f"{where}: replaying episode {index} under this run's configuration does "
                                    f"not reach its stored states (error {err:.3g}): the physics differs, so the "
                                    f"demos cannot be rescored")
    return dataclasses.replace(ep, obs=obs, rewards=rewards, success=success, succeeded=bool(success.any()))
