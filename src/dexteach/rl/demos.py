"""What the learner needs from demonstrations, an in-memory implementation and a tiny ``.npz`` format.

`DemoData` is the interface of ``dexteach.demos.DemoDataset`` that the learner uses; anything with it works.
`ArrayDemos` implements it from per-step arrays (obs, actions, subtask, episode, reward) and is what the
``.npz`` loader returns. The npz format: arrays ``obs`` (M, obs_dim) float32, ``actions`` (M, action_dim)
float32, ``subtask`` (M,) int (subtask index of each step), ``episode`` (M,) int (demo id of each step),
optional ``reward`` (M,) float and optional scalars/arrays ``task`` (str) and ``subtasks`` (str names).

`ArrayDemos` holds the actions it is given (``actions_raw``); `ArrayDemos.filtered` applies eq 15-16 per demo,
like ``DemoDataset.filtered``. Its ``arrays(filtered=True)`` gives the filtered actions once a filter ran and
otherwise the given ones: in-memory arrays are the caller's prepared data. Recorded files (``DemoDataset``) are
strict and raise instead. rl reads no demo file but its own npz: a `DemoLoader` the command layer gives it
(``dexteach.demos.source``) reads ``PATH`` or ``PATH:0,2,5`` of any format.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from dexteach.errors import DexteachError


@runtime_checkable
class DemoData(Protocol):
    """Demonstrations segmented into subtasks (see ``dexteach.demos.DemoDataset``)."""

    task: str
    obs_dim: int
    action_dim: int
    subtasks: tuple[str, ...]
    num_episodes: int

    def arrays(self, subtask: int | None = None, filtered: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(obs, actions) of the steps of ``subtask`` (None = all); ``filtered=True``: after eq 15-16, else raw."""
        ...

    def subtask_returns(self, subtask: int) -> np.ndarray: ...

    def subtask_lengths(self, subtask: int) -> np.ndarray: ...

    def completes(self, subtask: int) -> np.ndarray:
        """Per demo (all of them, in order): whether a step is labelled after ``subtask`` (bool)."""
        ...


DemoLoader = Callable[[str], DemoData]
"""Reads a demo spec (a path, or ``PATH:0,2,5``) into `DemoData`; one-line `DexteachError` when it cannot."""


class ArrayDemos:
    """`DemoData` over per-step arrays held in memory."""

    def __init__(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        subtask: np.ndarray,
        episode: np.ndarray,
        reward: np.ndarray | None = None,
        task: str = "",
        subtasks: tuple[str, ...] = (),
        filtered_actions: np.ndarray | None = None,
        filter_params: dict | None = None,
    ):
        self.obs = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)
        self.actions_raw = np.asarray(actions, dtype=np.float32).reshape(len(actions), -1)
        self.actions = self.actions_raw if filtered_actions is None else np.asarray(
            filtered_actions, dtype=np.float32).reshape(self.actions_raw.shape)
        self.filter_params = filter_params
        self.subtask = np.asarray(subtask, dtype=np.int64).reshape(-1)
        self.episode = np.asarray(episode, dtype=np.int64).reshape(-1)
        self.reward = None if reward is None else np.asarray(reward, dtype=np.float64).reshape(-1)
        n = len(self.obs)
        if not (len(self.actions) == len(self.subtask) == len(self.episode) == n):
            raise DexteachError("demo arrays obs/actions/subtask/episode must have the same length")
        if self.reward is not None and len(self.reward) != n:
            raise DexteachError("demo array 'reward' must have one entry per step")
        self.task, self.subtasks = str(task), tuple(str(s) for s in subtasks)
        self.obs_dim, self.action_dim = self.obs.shape[1], self.actions.shape[1]
        self._episodes = np.unique(self.episode)
        self.num_episodes = len(self._episodes)

    def arrays(self, subtask: int | None = None, filtered: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(obs, actions) of every step, or of the steps labelled `subtask`; filtered=False: the given actions."""
        act = self.actions if filtered else self.actions_raw
        if subtask is None:
            return self.obs, act
        m = self.subtask == subtask
        return self.obs[m], act[m]

    def _rebuild(self, rows: np.ndarray | slice, filtered_actions: np.ndarray | None, filter_params: dict | None,
                 episode: np.ndarray | None = None) -> ArrayDemos:
        return ArrayDemos(self.obs[rows], self.actions_raw[rows], self.subtask[rows],
                          self.episode[rows] if episode is None else episode,
                          None if self.reward is None else self.reward[rows], self.task, self.subtasks,
                          None if filtered_actions is None else filtered_actions[rows], filter_params)

    def filtered(self, config) -> ArrayDemos:
        """Eq 15-16 on each demo's given actions, in step order (``config``: a ``dexteach.demos.FilterConfig``)."""
        from dexteach.filters import filter_actions

        out = np.array(self.actions_raw, copy=True)
        for e in self._episodes:
            rows = np.flatnonzero(self.episode == e)
            out[rows] = filter_actions(self.actions_raw[rows], config, self.obs[rows])
        return self._rebuild(slice(None), out, config.to_dict())

    def select(self, indices: list[int]) -> ArrayDemos:
        """The demos at positions ``indices`` of the sorted demo ids, renumbered 0..len-1 in that order."""
        for i in indices:
            if not 0 <= i < self.num_episodes:
                raise DexteachError(f"episode index {i} out of range: the demos have {self.num_episodes} "
                                    f"episode(s) (0..{self.num_episodes - 1})")
        parts = [np.flatnonzero(self.episode == self._episodes[i]) for i in indices]
        rows = np.concatenate(parts)
        new_ids = np.concatenate([np.full(len(p), j) for j, p in enumerate(parts)])
        filt = None if self.filter_params is None else self.actions
        return self._rebuild(rows, filt, self.filter_params, episode=new_ids)

    def changed_share(self) -> float:
        """Share of action components where the filtered actions differ from the given ones."""
        return float(np.mean(self.actions != self.actions_raw)) if self.actions.size else 0.0

    def _per_episode(self, subtask: int, values: np.ndarray) -> np.ndarray:
        m = self.subtask == subtask
        return np.array([values[m & (self.episode == e)].sum() for e in self._episodes], dtype=np.float64)

    def subtask_returns(self, subtask: int) -> np.ndarray:
        """Per demo, the sum of rewards over the steps of `subtask` (needs ``reward``)."""
        if self.reward is None:
            raise DexteachError("these demos have no rewards; set curriculum human_returns or thresholds")
        return self._per_episode(subtask, self.reward)

    def subtask_lengths(self, subtask: int) -> np.ndarray:
        """Per demo, the number of steps of `subtask`."""
        return self._per_episode(subtask, np.ones(len(self.subtask)))

    def completes(self, subtask: int) -> np.ndarray:
        """Per demo: whether a step is labelled after `subtask`."""
        later = self.subtask > subtask
        return np.array([bool(later[self.episode == e].any()) for e in self._episodes], dtype=bool)


class ConcatDemos:
    """Several `DemoData` seen as one (used by teach-cmd add-demos)."""

    def __init__(self, parts: list[DemoData]):
        self.parts = list(parts)
        first = self.parts[0]
        self.task, self.obs_dim, self.action_dim = first.task, first.obs_dim, first.action_dim
        self.subtasks = first.subtasks
        self.num_episodes = sum(p.num_episodes for p in self.parts)

    def arrays(self, subtask: int | None = None, filtered: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Concatenated (obs, actions) of all parts."""
        pairs = [p.arrays(subtask, filtered) for p in self.parts]
        return np.concatenate([o for o, _ in pairs]), np.concatenate([a for _, a in pairs])

    def subtask_returns(self, subtask: int) -> np.ndarray:
        """Concatenated per-demo returns."""
        return np.concatenate([p.subtask_returns(subtask) for p in self.parts])

    def subtask_lengths(self, subtask: int) -> np.ndarray:
        """Concatenated per-demo lengths."""
        return np.concatenate([p.subtask_lengths(subtask) for p in self.parts])

    def completes(self, subtask: int) -> np.ndarray:
        """Concatenated per-demo completion flags."""
        return np.concatenate([p.completes(subtask) for p in self.parts])


def save_npz(path: str | Path, demos: ArrayDemos) -> None:
    """Write `demos` in the npz format of this module."""
    extra = {} if demos.reward is None else {"reward": demos.reward}
    np.savez(
        path,
        obs=demos.obs,
        actions=demos.actions,
        subtask=demos.subtask,
        episode=demos.episode,
        task=np.array(demos.task),
        subtasks=np.array(demos.subtasks, dtype=str),
        **extra,
    )


def load_npz(path: str | Path) -> ArrayDemos:
    """Read the npz format of this module; a missing array or a file that is no npz raises `DexteachError`."""
    import zipfile

    try:
        with np.load(path, allow_pickle=False) as z:
            return _from_npz(path, z)
    except DexteachError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError, TypeError) as exc:
        why = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:120]
        raise DexteachError(f"{path} is not a demo file (npz: {type(exc).__name__}: {why})") from None


def _from_npz(path: str | Path, z) -> ArrayDemos:
    if not hasattr(z, "files"):  # np.load of a plain .npy gives an array, not an archive
        raise DexteachError(f"{path} is not a demo file (npz: a single array, not an archive of named arrays)")
    missing = [k for k in ("obs", "actions", "subtask", "episode") if k not in z]
    if missing:
        raise DexteachError(f"{path}: demo npz lacks array(s) {', '.join(missing)}")
    demos = ArrayDemos(z["obs"], z["actions"], z["subtask"], z["episode"], z["reward"] if "reward" in z else None,
                       task=str(z["task"]) if "task" in z else "",
                       subtasks=tuple(z["subtasks"].tolist()) if "subtasks" in z else ())
    for name, a in (("obs", demos.obs), ("actions", demos.actions_raw), ("reward", demos.reward)):
        if a is not None and not np.isfinite(a).all():
            raise DexteachError(f"{path}: demo array {name!r} contains NaN or inf (first at step "
                                f"{int(np.argwhere(~np.isfinite(a))[0][0])})")
    return demos


def validate_demos(demos: DemoData, task: str, obs_dim: int, action_dim: int, subtasks: tuple[str, ...]) -> None:
    """Raise a one-line `DexteachError` when the demos do not fit the task / env."""
    if demos.task and task and demos.task != task:
        raise DexteachError(f"demos are for task {demos.task!r}, not {task!r}")
    if demos.obs_dim != obs_dim:
        raise DexteachError(f"demo obs_dim {demos.obs_dim} != env obs_dim {obs_dim}")
    if demos.action_dim != action_dim:
        raise DexteachError(f"demo action_dim {demos.action_dim} != env action_dim {action_dim}")
    if demos.subtasks and subtasks and tuple(demos.subtasks) != tuple(subtasks):
        raise DexteachError(f"demo subtasks {tuple(demos.subtasks)} != env subtasks {tuple(subtasks)}")


def human_completion(demos: DemoData, subtask: int, num_subtasks: int | None = None) -> float:
    """The share of the demos that complete `subtask`: those with at least one step labelled after it.

    A demo's labels move past a subtask the step its predicate first holds (the recorder's labelling), so this
    is the demonstrators' rate of what the learner's ``subtask_done_rate`` measures for the first subtask.
    ``num_subtasks`` is the env's count (default: the demos' names; files without names have none). 0 where no
    demo completes it.
    """
    n = num_subtasks if num_subtasks is not None else len(demos.subtasks)
    if subtask + 1 >= n:
        raise DexteachError(f"subtask {subtask} is the last one: nothing after it to complete")
    done = np.asarray(demos.completes(subtask), dtype=bool)
    return float(done.mean()) if done.size else 0.0


def human_return(demos: DemoData, subtask: int, max_episode_steps: int) -> float:
    """r_h^i: the demos' return up to the end of `subtask`, per step, scaled to a full episode.

    For each demo: (sum of rewards over subtasks 0..i) / (number of steps of subtasks 0..i); the mean over the
    demos with at least one such step, times ``max_episode_steps``. That is the episode return a robot would
    collect if it earned reward at the demonstrator's rate for a whole episode, comparable with r_bar.
    """
    ret = sum(np.asarray(demos.subtask_returns(j), dtype=np.float64) for j in range(subtask + 1))
    length = sum(np.asarray(demos.subtask_lengths(j), dtype=np.float64) for j in range(subtask + 1))
    ok = length > 0
    if not np.any(ok):
        raise DexteachError(f"no demo steps up to subtask {subtask}; cannot derive the threshold r_h")
    return float(np.mean(ret[ok] / length[ok]) * max_episode_steps)
