"""Start states for demos of one subtask (Algorithm 1, lines 3-6): ``--from-state SOURCE`` of ``demos record|synth``.

SOURCE is one of

- ``FILE.hdf5:EP:STEP``: the stored flat sim state of step STEP of episode EP of a demo file (0 <= STEP <= T);
- a states file ``*.npz`` written by a waiting run (`dexteach.rl.states`): one start state per saved env;
- a run dir: its ``states/waiting_subtask<i>.npz`` for the requested subtask, else its newest states file.

Every state comes back as a `dexteach.demos.record.StartState`: the flat `StateCodec` vector for the recording
task plus the observation stored with it; a state of another task, or of a differently built scene (other state
size), is refused with one clear line.
"""

from __future__ import annotations

import json
import os
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dexteach import rundir
from dexteach.errors import DexteachError
from dexteach.tasks.config import stored_config

_DEMO_STEP = re.compile(r"^(?P<file>.+\.(hdf5|h5)):(?P<ep>-?\d+):(?P<step>-?\d+)$")


@dataclass
class StartStates:
    """Start states, where they came from, and the task config recorded with them (if known)."""

    states: list  # of StartState
    source: str
    task_config: dict | None = None


def load_start_states(source: str | os.PathLike, codec, task: str, subtask: int | None = None) -> StartStates:
    """Resolve ``--from-state SOURCE`` for ``task`` (see the module docstring)."""
    text = str(source)
    m = _DEMO_STEP.match(text)
    if m:
        return _from_demo(Path(m["file"]), int(m["ep"]), int(m["step"]), codec, task)
    path = Path(text)
    if path.is_dir():
        return _from_npz(_run_dir_states(path, subtask), codec, task)
    if path.suffix in (".hdf5", ".h5"):
        raise DexteachError(f"--from-state {text}: a demo step is FILE.hdf5:EPISODE:STEP (e.g. {text}:0:40)")
    if not path.is_file():
        raise DexteachError(f"--from-state {text}: no such states file, run dir or FILE.hdf5:EPISODE:STEP")
    return _from_npz(path, codec, task)


def _from_demo(path: Path, ep: int, step: int, codec, task: str) -> StartStates:
    from dexteach.demos.dataset import load_demos

    ds = load_demos(path, expect_task=task)
    if not 0 <= ep < ds.num_episodes:
        raise DexteachError(f"--from-state: {path} has episodes 0..{ds.num_episodes - 1}, not {ep}")
    states = ds.episodes[ep].states
    if not 0 <= step < states.shape[0]:
        raise DexteachError(f"--from-state: episode {ep} of {path} has states 0..{states.shape[0] - 1}, not {step}")
    if states.shape[1] != codec.size:
        raise DexteachError(f"--from-state: {path} stores {states.shape[1]} state values per step, "
                            f"this task's state has {codec.size} (recorded with another scene?)")
    from dexteach.demos.record import StartState

    obs = _matching_obs(ds.episodes[ep].obs[step], codec)
    start = StartState(states[step].copy(), obs, f"{path.name}:{ep}:{step}")
    return StartStates([start], f"{path}:{ep}:{step}", ds.task_config)


def _run_dir_states(run_dir: Path, subtask: int | None) -> Path:
    folder = run_dir / rundir.STATES
    if subtask is not None and (folder / f"waiting_subtask{subtask}.npz").is_file():
        return folder / f"waiting_subtask{subtask}.npz"
    files = sorted(folder.glob("*.npz"), key=lambda p: p.stat().st_mtime) if folder.is_dir() else []
    if not files:
        raise DexteachError(f"--from-state {run_dir}: no saved states in {folder} (a run writes them while it "
                            f"waits for demos)")
    return files[-1]


def _from_npz(path: Path, codec, task: str) -> StartStates:
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise DexteachError(f"--from-state: cannot read states file {path}: {exc}") from None
    saved_task = str(data["task"]) if "task" in data else None
    if saved_task != task:
        raise DexteachError(f"--from-state: {path} holds states of task {saved_task!r}, not {task!r}")
    if "episode_step" not in data:
        raise DexteachError(f"--from-state: {path} has no per-env states")
    from dexteach.demos.record import StartState

    n = int(np.asarray(data["episode_step"]).shape[0])
    obs = data.get("obs")
    states = [StartState(codec.from_env_state(data, i), None if obs is None else _matching_obs(obs[i], codec),
                         f"{path.name}:{i}") for i in range(n)]
    try:
        cfg = json.loads(str(data["task_config"])) if "task_config" in data else None
    except json.JSONDecodeError:
        cfg = None
    from dexteach.tasks import config_type

    return StartStates(states, str(path), stored_config(cfg, config_type(task)))


def _matching_obs(obs: np.ndarray, codec) -> np.ndarray | None:
    """The stored observation when it fits the recording task (another layout: recompute it from the state)."""
    obs = np.asarray(obs, np.float32)
    return obs.copy() if obs.shape == (codec.obs_dim,) else None


def config_differences(stored: dict | None, current: dict) -> list[str]:
    """Task-config keys whose stored value differs from the recording env's (tuples and lists compare equal)."""
    if not stored:
        return []
    norm = lambda v: list(v) if isinstance(v, (list, tuple)) else v  # noqa: E731
    return sorted(k for k in set(stored) | set(current) if norm(stored.get(k)) != norm(current.get(k)))
