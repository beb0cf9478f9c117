"""`DemoDataset`: the episodes of one task plus their metadata, and its Minari-compatible HDF5 file.

File layout (that of Minari's ``main_data.hdf5``, so Minari's HDF5 storage reads it; see `export_minari` for a
full Minari dataset folder):

- ``episode_<i>/`` with attrs ``id``, ``total_steps``, ``seed`` (if any) and ``dexteach`` (JSON episode attrs);
  datasets ``observations`` (T+1, D), ``actions`` (T, A), ``rewards``, ``terminations``, ``truncations`` (T,);
- ``episode_<i>/infos/``: ``actions_raw`` (T, A), ``states`` (T+1, S), ``success``, ``subtask``, ``timestamps``
  (T,), ``hand_joints`` (T, 2, 26, 3), ``hand_valid`` (T, 2, 26), ``palm`` (T, 2, 7);
- root attr ``dexteach``: JSON metadata (format, task, obs_dim, action_dim, subtasks, config, task_config (the
  full task configuration of the env that recorded the demos, ``dataclasses.asdict``), retargeter, git_commit,
  filter, num_episodes).

Writes are atomic (a temp file ``.<name>.<pid>.<random>.tmp`` in the same folder, then ``os.replace``);
`DemoWriter` saves after every episode, and a temp file left by a killed writer is removed at the next start.

Subtask splits never copy data: `subtask_segments` returns contiguous step ranges whose arrays are views.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dexteach.demos.episode import ARRAYS, ATTRS, Episode
from dexteach.errors import DexteachError
from dexteach.filters import FilterConfig, filter_actions
from dexteach.proc import pid_alive
from dexteach.tasks.config import stored_config

FORMAT = "dexteach-demos/1"
_INFOS = ("actions_raw", "states", "success", "subtask", "timestamps", "hand_joints", "hand_valid", "palm")
_MAIN = {"observations": "obs", "actions": "actions", "rewards": "rewards", "terminations": "terminations",
         "truncations": "truncations"}


@dataclass(frozen=True)
class Segment:
    """Steps ``[start, stop)`` of episode ``episode``; its arrays are views into that episode."""

    episode: Episode
    index: int
    start: int
    stop: int

    @property
    def obs(self) -> np.ndarray:
        """(n, D) observations at the segment's steps (a view)."""
        return self.episode.obs[self.start:self.stop]

    @property
    def actions(self) -> np.ndarray:
        """(n, A) actions (a view)."""
        return self.episode.actions[self.start:self.stop]

    @property
    def rewards(self) -> np.ndarray:
        """(n,) rewards (a view)."""
        return self.episode.rewards[self.start:self.stop]


def git_commit(cwd: str | os.PathLike | None = None) -> str:
    """The current git commit of ``cwd`` (or ``""`` outside a repository)."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


class DemoDataset:
    """Demonstrations of one task; the BC / RL code only sees this (no file-format library leaks out)."""

    def __init__(self, episodes: list[Episode], task: str, subtasks: tuple[str, ...] | list[str] = (),
                 config: dict | None = None, retargeter: str = "", git_commit: str = "",
                 filter_params: dict | None = None, obs_dim: int | None = None, action_dim: int | None = None,
                 task_config: dict | None = None):
        self.episodes = list(episodes)
        self.task_config = None if task_config is None else dict(task_config)  # asdict(TaskConfig) of the recorder
        self.task = task
        self.subtasks = tuple(subtasks)
        self.config = dict(config or {})
        self.retargeter = retargeter
        self.git_commit = git_commit
        self.filter_params = filter_params
        first = self.episodes[0] if self.episodes else None
        self.obs_dim = int(obs_dim if obs_dim is not None else first.obs.shape[1] if first else 0)
        self.action_dim = int(action_dim if action_dim is not None else first.actions.shape[1] if first else 0)
        for i, ep in enumerate(self.episodes):
            if ep.obs.shape[1] != self.obs_dim or ep.actions.shape[1] != self.action_dim:
                raise DexteachError(f"episode {i} has obs/action dims {ep.obs.shape[1]}/{ep.actions.shape[1]}, "
                                    f"dataset has {self.obs_dim}/{self.action_dim}")
            if self.subtasks and ep.subtask.size and (ep.subtask.min() < 0 or ep.subtask.max() >= len(self.subtasks)):
                raise DexteachError(f"episode {i} has subtask labels outside 0..{len(self.subtasks) - 1}")

    @property
    def num_episodes(self) -> int:
        """Number of episodes."""
        return len(self.episodes)

    def metadata(self) -> dict:
        """The file-level metadata (JSON-able)."""
        return {"format": FORMAT, "task": self.task, "obs_dim": self.obs_dim, "action_dim": self.action_dim,
                "subtasks": list(self.subtasks), "config": self.config, "retargeter": self.retargeter,
                "git_commit": self.git_commit, "filter": self.filter_params, "num_episodes": self.num_episodes,
                "task_config": self.task_config}

    # ---- subtask splits (no copies)
    def subtask_masks(self, subtask: int) -> list[np.ndarray]:
        """Per episode, the (T,) boolean mask of the steps labelled ``subtask``."""
        return [ep.subtask == subtask for ep in self.episodes]

    def subtask_segments(self, subtask: int | None = None) -> list[Segment]:
        """Contiguous runs of steps labelled ``subtask`` (None = whole episodes), as view-backed segments."""
        segs = []
        for i, ep in enumerate(self.episodes):
            if subtask is None:
                segs.append(Segment(ep, i, 0, ep.num_steps))
                continue
            m = np.concatenate([[False], ep.subtask == subtask, [False]]).astype(np.int8)
            edges = np.flatnonzero(np.diff(m))
            segs += [Segment(ep, i, int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]
        return segs

    def arrays(self, subtask: int | None = None, filtered: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(obs float32 [M, obs_dim], actions float32 [M, action_dim]) over the steps of ``subtask`` (None = all).

        ``obs`` is the observation the action was taken in (obs[:-1] rows). ``filtered=True``: the actions after
        the dataset's filter step (`filtered`; its parameters are ``filter_params``), and a `DexteachError` when
        no filter ever ran, so raw actions are never handed out as filtered ones. ``filtered=False``: actions_raw.
        """
        if filtered and self.filter_params is None:
            raise DexteachError("these demos were never filtered (eq 15-16): use dataset.filtered(FilterConfig(...)) "
                                "or `dexteach demos filter`, or ask for filtered=False (raw actions)")
        segs = self.subtask_segments(subtask)
        if not segs:
            return np.zeros((0, self.obs_dim), np.float32), np.zeros((0, self.action_dim), np.float32)
        obs = np.concatenate([s.obs for s in segs]).astype(np.float32, copy=False)
        src = "actions" if filtered else "actions_raw"
        act = np.concatenate([getattr(s.episode, src)[s.start:s.stop] for s in segs]).astype(np.float32, copy=False)
        return obs, act

    def changed_share(self) -> float:
        """Share of action components (over all steps) where ``actions`` differs from ``actions_raw``."""
        n = sum(ep.actions.size for ep in self.episodes)
        return float(sum(int((ep.actions != ep.actions_raw).sum()) for ep in self.episodes) / n) if n else 0.0

    def select(self, indices: list[int]) -> DemoDataset:
        """A dataset of the episodes at ``indices`` (in that order; arrays shared); bad indices raise one line."""
        for i in indices:
            if not 0 <= i < self.num_episodes:
                raise DexteachError(f"episode index {i} out of range: the demos have {self.num_episodes} "
                                    f"episode(s) (0..{self.num_episodes - 1})")
        return self._replace(episodes=[self.episodes[i] for i in indices])

    def _replace(self, **changes) -> DemoDataset:
        # a shallow copy keeps every metadata attribute, including ones added after this method was written
        new = copy.copy(self)
        for k, v in changes.items():
            setattr(new, k, v)
        return new

    def _with_subtask(self, subtask: int) -> list[tuple[Episode, np.ndarray]]:
        return [(ep, m) for ep, m in zip(self.episodes, self.subtask_masks(subtask), strict=True) if m.any()]

    def subtask_returns(self, subtask: int) -> np.ndarray:
        """Per demo containing ``subtask``: the sum of its rewards over that subtask's steps (float64)."""
        return np.array([float(ep.rewards[m].sum(dtype=np.float64)) for ep, m in self._with_subtask(subtask)])

    def subtask_lengths(self, subtask: int) -> np.ndarray:
        """Per demo containing ``subtask`` (same order as `subtask_returns`): its number of steps."""
        return np.array([int(m.sum()) for _, m in self._with_subtask(subtask)], dtype=int)

    def completes(self, subtask: int) -> np.ndarray:
        """Per demo (all, in order): whether a step is labelled after ``subtask`` (it completed that subtask)."""
        return np.array([bool((ep.subtask > subtask).any()) for ep in self.episodes], dtype=bool)

    def filtered(self, config: FilterConfig | None = None) -> DemoDataset:
        """A new dataset whose ``actions`` are eq 15-16 applied to ``actions_raw`` (raw arrays are shared).

        Always starts from ``actions_raw``, so filtering twice with other parameters does not compound.
        """
        config = config or FilterConfig()
        eps = [ep.with_actions(filter_actions(ep.actions_raw, config, ep.obs)) for ep in self.episodes]
        return self._replace(episodes=eps, filter_params=config.to_dict())


def _write(f, dataset: DemoDataset) -> None:
    f.attrs["dexteach"] = json.dumps(dataset.metadata())
    for i, ep in enumerate(dataset.episodes):
        g = f.create_group(f"episode_{i}")
        g.attrs["id"] = i
        g.attrs["total_steps"] = ep.num_steps
        if ep.seed is not None:
            g.attrs["seed"] = int(ep.seed)
        g.attrs["dexteach"] = json.dumps(ep.attrs())
        for key, name in _MAIN.items():
            g.create_dataset(key, data=getattr(ep, name))
        infos = g.create_group("infos")
        for name in _INFOS:
            infos.create_dataset(name, data=getattr(ep, name))


def _tmp_prefix(path: Path) -> str:
    return f".{path.name}."


def clean_stale_tmp(path: str | os.PathLike) -> list[Path]:
    """Remove temp files of ``path`` left by writers that are gone (killed mid-write); returns what was removed.

    Our temp names carry the writer's pid (``.<name>.<pid>.<random>.tmp``); a file whose pid no longer runs is
    stale. Temp files of a live writer are kept.
    """
    path = Path(path)
    removed = []
    if not path.parent.is_dir():
        return removed
    for tmp in path.parent.glob(f"{_tmp_prefix(path)}*.tmp"):
        pid_text = tmp.name[len(_tmp_prefix(path)):].split(".", 1)[0]
        if pid_text.isdigit() and int(pid_text) != os.getpid() and pid_alive(int(pid_text)):
            continue
        tmp.unlink(missing_ok=True)
        removed.append(tmp)
    return removed


def save_demos(dataset: DemoDataset, path: str | os.PathLike) -> Path:
    """Write ``dataset`` to ``path`` atomically (a temp file in the same folder, then ``os.replace``)."""
    import h5py

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f"{_tmp_prefix(path)}{os.getpid()}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
            _write(f, dataset)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


class DemoWriter:
    """Saves a growing demo file after every episode, so a kill or Ctrl-C loses no finished episode.

    ``make(episodes) -> DemoDataset`` wraps the episodes with the file's metadata; each `add` rewrites the whole
    file atomically (demo files are small: a few MB for a few dozen episodes). ``keep``: episodes already in the
    file (``--append``), written first, so their ids stay and a kill mid-append loses none of them. Stray temp
    files of ``path`` from a killed writer are removed when the writer is created.
    """

    def __init__(self, path: str | os.PathLike, make, keep: list[Episode] | None = None):
        self.path, self.make = Path(path), make
        self.episodes: list[Episode] = list(keep or [])
        self.kept = len(self.episodes)
        self.removed_tmp = clean_stale_tmp(self.path)

    def add(self, episode: Episode) -> Path:
        """Save every episode so far plus ``episode``; it counts as kept once the file holds it."""
        path = save_demos(self.make([*self.episodes, episode]), self.path)
        self.episodes.append(episode)
        return path

    @property
    def added(self) -> int:
        """Episodes this writer added (the file holds `kept` more)."""
        return len(self.episodes) - self.kept

    def __len__(self) -> int:
        return len(self.episodes)


MAX_STEPS = 100_000
"""Longest episode a file may declare: 28 minutes at 60 Hz (the tasks' episodes are 125-250 steps). A chunked
HDF5 file can declare any shape without storing it; reading a declared 500 000 steps took 4.4 GB."""
MAX_WIDTH = 10_000
"""Widest obs / action / state row a file may declare (the tasks: 436 / 52 / under 200)."""
MAX_INFLATION = 64
"""Declared array bytes may exceed the file's size at most this many times (plus 256 MB): our writer and
Minari's store arrays uncompressed, so a file that declares far more than it holds is unallocated chunks."""


def _json_attr(obj, where: str) -> dict:
    """The ``dexteach`` attribute of a file or episode group as a dict ({} when absent); one line when not JSON."""
    if "dexteach" not in obj.attrs:
        return {}
    try:
        data = json.loads(obj.attrs["dexteach"])
    except (TypeError, ValueError):
        raise DexteachError(f"{where}: its 'dexteach' attribute is not JSON text") from None
    if not isinstance(data, dict):
        raise DexteachError(f"{where}: its 'dexteach' attribute must be a JSON object, got {type(data).__name__}")
    return data


def _declared_bytes(g, i: int, meta: dict, where: str) -> int:
    """The bytes episode `i`'s arrays declare, each shape checked against ``total_steps`` and the limits.

    Reads only shapes and attributes, no data.
    """
    steps = g.attrs.get("total_steps")
    if isinstance(steps, np.integer | int) and not isinstance(steps, bool):
        steps = int(steps)
    else:
        raise DexteachError(f"{where}: episode {i} has no integer total_steps attribute")
    if not 1 <= steps <= MAX_STEPS:
        raise DexteachError(f"{where}: episode {i} declares {steps} steps; a demo has 1 to {MAX_STEPS}")
    dims = {"obs": meta.get("obs_dim"), "actions": meta.get("action_dim"), "actions_raw": meta.get("action_dim")}
    total = 0
    for name, (rows, tail, _) in ARRAYS.items():
        key = next((k for k, v in _MAIN.items() if v == name), None)
        d = g.get(key) if key else g["infos"].get(name)
        if d is None:
            raise KeyError(f"episode {i} lacks {name}")
        shape, want = tuple(d.shape), steps + 1 if rows == "T+1" else steps
        want_tail = tail if tail is not None else (dims[name],) if dims.get(name) is not None else None
        ok = bool(shape) and shape[0] == want and (want_tail is None or shape[1:] == tuple(want_tail))
        if ok and tail is None and want_tail is None:
            ok = len(shape) == 2 and shape[1] <= MAX_WIDTH
        if not ok:
            expect = f"({want}, {', '.join(map(str, want_tail))})" if want_tail is not None else f"({want}, W)"
            raise DexteachError(f"{where}: episode {i} declares {name} of shape {shape}; its total_steps {steps} "
                                f"needs {expect.replace(', )', ',)')}")
        total += int(np.prod(shape, dtype=np.int64)) * d.dtype.itemsize
    return total


def _read_episode(g) -> Episode:
    infos = g["infos"]
    arrays = {name: g[key][()] for key, name in _MAIN.items()}
    arrays |= {name: infos[name][()] for name in _INFOS}
    attrs = _json_attr(g, f"{g.file.filename} {g.name}")
    kw = {k: attrs[k] for k in ATTRS if k in attrs}
    return Episode(**arrays, **kw, extra=attrs.get("extra", {}))


def load_demos(path: str | os.PathLike, expect_task: str | None = None) -> DemoDataset:
    """Read a file written by `save_demos` (or `export_minari`); one clear `DexteachError` for bad files.

    Every declared shape is checked (`MAX_STEPS`, `MAX_WIDTH`, `MAX_INFLATION`) before any array is read, so a
    crafted file cannot ask for gigabytes; non-finite obs, actions or rewards are refused (`Episode.validate`).
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise DexteachError(f"demo file not found: {path}")
    try:
        with h5py.File(path, "r") as f:
            if "dexteach" not in f.attrs:
                raise DexteachError(f"{path} is not a dexteach demo file (no 'dexteach' metadata attribute)")
            meta = _json_attr(f, str(path))
            if meta.get("format") != FORMAT:
                raise DexteachError(f"{path} has demo format {meta.get('format')!r}, expected {FORMAT!r}")
            if expect_task is not None and meta.get("task") != expect_task:
                raise DexteachError(f"{path} holds demos for task {meta.get('task')!r}, expected {expect_task!r}")
            n = meta.get("num_episodes")
            if not isinstance(n, int) or isinstance(n, bool) or not 0 <= n <= len(f):
                raise DexteachError(f"{path}: num_episodes {n!r} does not match the {len(f)} group(s) in the file")
            for key in ("obs_dim", "action_dim"):
                if meta.get(key) is not None and not (isinstance(meta[key], int) and 0 < meta[key] <= MAX_WIDTH):
                    raise DexteachError(f"{path}: {key} {meta[key]!r} is not an int in [1, {MAX_WIDTH}]")
            declared = sum(_declared_bytes(f[f"episode_{i}"], i, meta, str(path)) for i in range(n))
            if declared > MAX_INFLATION * path.stat().st_size + 2**28:
                raise DexteachError(f"{path}: its arrays declare {declared / 2**20:.0f} MB but the file holds "
                                    f"{path.stat().st_size / 2**20:.1f} MB (unallocated chunks): refused")
            episodes = []
            for i in range(n):
                try:
                    episodes.append(_read_episode(f[f"episode_{i}"]))
                except DexteachError as exc:
                    raise DexteachError(f"{path}: episode {i}: {exc}") from None
    except DexteachError:
        raise
    except (OSError, KeyError, ValueError, TypeError, AttributeError) as exc:
        raise DexteachError(f"cannot read demo file {path} (truncated or corrupt?): {exc}") from None
    from dexteach.tasks import config_type  # the registry imports the engine: only here

    return DemoDataset(episodes, meta["task"], meta.get("subtasks", ()), meta.get("config"),
                       meta.get("retargeter", ""), meta.get("git_commit", ""), meta.get("filter"),
                       meta.get("obs_dim"), meta.get("action_dim"),
                       stored_config(meta.get("task_config"), config_type(meta["task"])))


def export_minari(dataset: DemoDataset, dataset_id: str, description: str = "", author: str = "dexteach",
                  author_email: str = "unknown"):
    """Create a real Minari dataset (``$MINARI_DATASETS_PATH/<id>/data/main_data.hdf5``); returns it.

    Uses ``create_dataset_from_buffers(env=None, ...)`` with explicit Box spaces; our side channels go into
    ``infos`` (always a dict, never None: Minari's HDF5 loader breaks on ``infos=None``). Our metadata is added to
    the file afterwards, so `load_demos` reads the exported file too.
    """
    import h5py
    import minari
    from gymnasium.spaces import Box
    from minari.data_collector import EpisodeBuffer

    buffers = [
        EpisodeBuffer(id=i, seed=ep.seed, observations=ep.obs, actions=ep.actions, rewards=ep.rewards,
                      terminations=ep.terminations, truncations=ep.truncations,
                      infos={name: getattr(ep, name) for name in _INFOS})
        for i, ep in enumerate(dataset.episodes)
    ]
    obs_space = Box(-np.inf, np.inf, (dataset.obs_dim,), np.float32)
    act_space = Box(-1.0, 1.0, (dataset.action_dim,), np.float32)
    try:
        with warnings.catch_warnings():  # env=None: Minari warns that there is no env spec / eval env
            warnings.filterwarnings("ignore", message=".*(eval_env|env_spec).*", category=UserWarning)
            ds = minari.create_dataset_from_buffers(
                dataset_id, buffers, env=None, observation_space=obs_space, action_space=act_space,
                algorithm_name="human-teleop", author=author, author_email=author_email,
                code_permalink=f"git:{dataset.git_commit or 'unknown'}",
                description=description or f"dexteach {dataset.task}",
                requirements=["mujoco==4.0.1"], data_format="hdf5")
    except ValueError as exc:
        raise DexteachError(f"cannot export Minari dataset {dataset_id!r}: {exc}") from None
    main = Path(ds.storage.data_path) / "main_data.hdf5"
    with h5py.File(main, "a") as f:
        f.attrs["dexteach"] = json.dumps(dataset.metadata())
        for i, ep in enumerate(dataset.episodes):
            f[f"episode_{i}"].attrs["dexteach"] = json.dumps(ep.attrs())
    return ds
