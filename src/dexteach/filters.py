"""The demonstration filters of eq 15 and eq 16 (thesis Sec. IV-B, Algorithm 1 line 5), applied per episode.

Part of the method, not of the recording: both `dexteach.demos` (files, `demos filter`) and `dexteach.rl` (the
training config's ``filter`` section, npz demos) use them, so they live beside neither. Never in place.

eq 15: components with ``|a| < a_threshold`` are set to 0.
eq 16: components farther than ``epsilon`` from the mean of the same component over the step's k nearest
neighbours are replaced by that mean (means are taken over the eq-15 output, the step itself excluded).

Neighbourhoods: ``"time"`` (the k steps nearest in time; a window that slides inward at the episode ends) or
``"state"`` (k nearest observations, sklearn ``NearestNeighbors``, Euclidean). Default ``"time"``: the observation
mixes units (positions, scaled velocities, forces x 10), so Euclidean state distance is dominated by the noisiest
channels, and it also contains the previous actions, which leaks the very noise being filtered into the
neighbourhood; within one 60 Hz demonstration the nearest states are the temporally adjacent ones anyway. Time
windows are deterministic, cost O(T k) and need no observation scaling.

``method="none"`` is the explicit choice not to filter (``dexteach train --filter none``): the "filtered" actions
are then a copy of the raw ones, and the dataset records that choice instead of looking never-filtered.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Annotated, Literal

import numpy as np
import tyro

from dexteach.errors import DexteachError, check_choice


@dataclass
class FilterConfig:
    """Parameters of eq 15-16 (Algorithm 1 line 5); the thesis gives no values, these are our defaults."""

    a_threshold: float = 0.02
    """Eq 15: action components with |a| below this become 0."""
    epsilon: float = 0.1
    """Eq 16: components at least this far from their neighbours' mean are replaced by that mean."""
    k: int = 6
    """Eq 16: number of neighbours."""
    neighbourhood: Literal["time", "state"] = "time"
    """Eq 16 neighbours: the k steps nearest in time, or the k nearest observations."""
    dims: tuple[int, ...] | None = None
    """Restrict both filters to these action indices (None = all)."""
    method: Annotated[Literal["thesis", "none"], tyro.conf.arg(aliases=("--filter",))] = "thesis"
    """'thesis': eq 15 then eq 16; 'none': keep the raw actions (a recorded choice, not a missing step)."""

    def to_dict(self) -> dict:
        """Plain dict (stored in the dataset metadata)."""
        d = asdict(self)
        d["dims"] = None if self.dims is None else list(self.dims)
        return d


def zero_small(actions: np.ndarray, a_threshold: float) -> np.ndarray:
    """Eq 15 on (T, A): a copy with components ``|a| < a_threshold`` set to 0."""
    a = np.array(actions, dtype=float, copy=True)
    a[np.abs(a) < a_threshold] = 0.0
    return a


def time_neighbours(n: int, k: int) -> np.ndarray:
    """(n, min(k, n-1)) indices of the k steps nearest in time to each step, excluding the step itself."""
    k = min(k, n - 1)
    t = np.arange(n)
    lo = np.clip(t - (k + 1) // 2, 0, n - 1 - k)
    win = lo[:, None] + np.arange(k + 1)  # k+1 consecutive steps containing t
    keep = win != t[:, None]
    return win[keep].reshape(n, k)


def state_neighbours(obs: np.ndarray, k: int) -> np.ndarray:
    """(n, min(k, n-1)) indices of the k nearest observations to each step (itself excluded)."""
    from sklearn.neighbors import NearestNeighbors

    n = obs.shape[0]
    k = min(k, n - 1)
    nn = NearestNeighbors(n_neighbors=k + 1).fit(obs)
    _, idx = nn.kneighbors(obs)
    out = np.empty((n, k), dtype=int)
    for i in range(n):  # drop the query itself wherever it landed among ties
        row = idx[i][idx[i] != i]
        out[i] = row[:k]
    return out


def knn_replace(actions: np.ndarray, neighbours: np.ndarray, epsilon: float) -> np.ndarray:
    """Eq 16 on (T, A): components outside (mean - eps, mean + eps) of their neighbours' mean become the mean."""
    mean = actions[neighbours].mean(axis=1)
    out = np.array(actions, dtype=float, copy=True)
    far = np.abs(out - mean) >= epsilon
    out[far] = mean[far]
    return out


def filter_actions(actions: np.ndarray, config: FilterConfig, obs: np.ndarray | None = None) -> np.ndarray:
    """Eq 15 then eq 16 on one episode's actions (T, A); ``obs`` (>= T rows) is needed for "state"."""
    check_choice("filter method", config.method, ("thesis", "none"))
    check_choice("filter neighbourhood", config.neighbourhood, ("time", "state"))
    if config.k < 1 or config.epsilon < 0 or config.a_threshold < 0:
        raise DexteachError("filter needs k >= 1, epsilon >= 0 and a_threshold >= 0")
    if config.method == "none":
        return np.array(actions, copy=True)
    a = np.asarray(actions, dtype=float)
    n = a.shape[0]
    dims = np.arange(a.shape[1]) if config.dims is None else np.asarray(config.dims, int)
    sub = zero_small(a[:, dims], config.a_threshold)
    if n >= 2:
        if config.neighbourhood == "time":
            nb = time_neighbours(n, config.k)
        else:
            if obs is None:
                raise DexteachError("the 'state' filter neighbourhood needs the observations")
            nb = state_neighbours(np.asarray(obs, float)[:n], config.k)
        sub = knn_replace(sub, nb, config.epsilon)
    out = a.copy()
    out[:, dims] = sub
    return out.astype(np.asarray(actions).dtype, copy=False)
