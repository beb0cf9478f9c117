"""Demonstrations: hand tracking, retargeting, base PD, the episode store and exporters.

Importing this package is light (numpy only; h5py, sklearn, minari and matplotlib load on first use; no mujoco).
"""

from __future__ import annotations

from dexteach.demos.dataset import DemoDataset, load_demos, save_demos
from dexteach.demos.episode import Episode, EpisodeBuilder

__all__ = ["DemoDataset", "Episode", "EpisodeBuilder", "load_demos", "save_demos"]
