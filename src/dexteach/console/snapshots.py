"""What the robot is doing: a few envs of the checkpoint's policy, rendered headless with MuJoCo's renderer.

Runs in the console process (a background thread), never in the trainer. Whenever the checkpoint is at least
``every`` iterations newer than the last picture, it rolls out ``envs`` envs with the policy's mean action
and renders each of them at ``frames`` moments of one episode: a grid, one row per env, time left to right.
"""

from __future__ import annotations

import io
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dexteach import rundir
from dexteach.errors import DexteachError


@dataclass
class SnapshotConfig:
    """How the console renders the policy."""

    every: int = 50
    """Render again once the checkpoint is this many iterations newer."""
    envs: int = 3
    """Envs shown (rows of the strip)."""
    frames: int = 5
    """Moments of the episode shown per env (columns)."""
    width: int = 200
    """Width of one frame in pixels."""
    height: int = 150
    """Height of one frame in pixels."""


def render_strip(run_dir: Path, config: dict[str, Any], snap: SnapshotConfig) -> tuple[bytes, dict[str, Any]]:
    """PNG bytes of the strip and what it shows (iteration, steps of each column)."""
    import torch
    from PIL import Image

    from dexteach.envs.vec import make_env, run_env_kwargs
    from dexteach.render import FrameRenderer
    from dexteach.rl.run import actor, load_policy, load_run

    if config.get("task") == "toy":
        raise DexteachError("the toy env has no 3D scene to render")
    cfg, run = load_run(run_dir)
    torch.set_num_threads(1)
    env = make_env(cfg.task, snap.envs, seed=cfg.seed + 20_000, device="cpu",
                   **run_env_kwargs(cfg.task, cfg.env_kwargs, run.get("task_config")))
    policy, ckpt = load_policy(run_dir, cfg, env.obs_dim, env.action_dim)
    act = actor(policy)
    steps = env.max_episode_steps - 1
    marks = sorted({round(k * steps / max(snap.frames - 1, 1)) for k in range(snap.frames)})
    renderers = [FrameRenderer(env, snap.width, snap.height, env_id=i) for i in range(snap.envs)]
    grid = np.zeros((snap.envs * snap.height, len(marks) * snap.width, 3), dtype=np.uint8)
    try:
        obs = env.reset()
        with torch.inference_mode():
            for t in range(steps + 1):
                if t in marks:
                    col = marks.index(t)
                    for i, r in enumerate(renderers):
                        grid[i * snap.height:(i + 1) * snap.height, col * snap.width:(col + 1) * snap.width] = r.frame()
                if t < steps:
                    obs, *_ = env.step(act(obs))
    finally:
        for r in renderers:
            r.close()
    buf = io.BytesIO()
    Image.fromarray(grid).save(buf, format="PNG")
    return buf.getvalue(), {"iteration": int(ckpt.get("iteration", 0)), "steps": marks, "envs": snap.envs,
                            "subtask": ckpt.get("subtask")}


class Snapshotter:
    """Background thread keeping the latest strip of one run (started on the page's first request)."""

    def __init__(self, run_dir: Path, config_reader, latest_iteration, snap: SnapshotConfig):
        self.run_dir, self._config, self._latest, self.snap = run_dir, config_reader, latest_iteration, snap
        self.png: bytes | None = None
        self.info: dict[str, Any] = {"state": "waiting for the first checkpoint"}
        self._mtime = 0.0
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        """Start the thread once."""
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._loop, name="console-render", daemon=True)
                self._thread.start()

    def _due(self) -> bool:
        """A checkpoint newer than the picture, and (for a later picture) `every` iterations further on."""
        try:
            mtime = (self.run_dir / rundir.CHECKPOINT).stat().st_mtime
        except OSError:
            return False
        if mtime == self._mtime:
            return False
        shown = self.info.get("iteration")
        if shown is not None and self._latest() - shown < self.snap.every:
            return False
        self._mtime = mtime
        return True

    def _loop(self) -> None:
        while True:
            if self._due():
                config = self._config()
                if config.get("task") == "toy":
                    self.info = {"state": "the toy env has no 3D scene to render"}
                    return
                self.info = {**self.info, "state": "rendering"}
                try:
                    png, info = render_strip(self.run_dir, config, self.snap)
                    self.png, self.info = png, {**info, "state": "ok", "at": time.time()}
                except Exception as exc:  # rendering is best effort: the page shows why it failed
                    self.info = {**self.info, "state": f"render failed: {str(exc).splitlines()[0][:200]}"}
            time.sleep(2.0)
