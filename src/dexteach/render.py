"""Headless rendering of one env of a batched task, and MP4 writing via imageio.

MuJoCo picks its OpenGL backend from ``MUJOCO_GL`` when it is imported; with no display, ``import dexteach``
defaults it to EGL (``MUJOCO_GL=osmesa`` is the fallback), so rendering works on a server. Rendering is CPU-bound
here (software GL): use it for videos, not for pixel observations in training.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from dexteach.errors import DexteachError


class FrameRenderer:
    """Renders env ``env_id`` of a task from its ``overview`` camera (or a named one)."""

    def __init__(self, task, width: int = 640, height: int = 480, camera: str = "overview", env_id: int = 0):
        import mujoco

        self.task, self.camera, self.env_id = task, camera, env_id
        try:
            self._renderer = mujoco.Renderer(task.model, height, width)
        except Exception as exc:  # no usable GL context
            if os.environ.get("MUJOCO_GL") == "egl":
                raise DexteachError(
                    f"cannot open an EGL context ({exc}); try MUJOCO_GL=osmesa (apt-get install libosmesa6)"
                ) from exc
            raise DexteachError(f"cannot render: {exc}") from exc

    def frame(self) -> np.ndarray:
        """(H, W, 3) uint8 image of the current state."""
        self._renderer.update_scene(self.task.render_data(self.env_id), camera=self.camera)
        return self._renderer.render()

    def close(self) -> None:
        """Release the GL context."""
        self._renderer.close()


def write_video(path: str | Path, frames: Iterator[np.ndarray] | list[np.ndarray], fps: int = 30) -> Path:
    """Write frames to an MP4 (H.264 through imageio-ffmpeg), atomically (tmp file, then rename)."""
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    n = 0
    with imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=1, quality=7) as w:
        for f in frames:
            w.append_data(f)
            n += 1
    if n == 0:
        tmp.unlink(missing_ok=True)
        raise DexteachError("no frames to write")
    os.replace(tmp, path)
    return path


def rollout_frames(task, policy: Callable, steps: int, every: int = 2, **renderer_kw) -> Iterator[np.ndarray]:
    """Step ``task`` with ``policy(obs) -> actions`` and yield a frame of env 0 every ``every`` steps.

    Stops when env 0's episode ends (the env would show its reset state next).
    """
    import torch

    r = FrameRenderer(task, **renderer_kw)
    try:
        obs = task.reset()
        yield r.frame()
        for i in range(steps):
            with torch.inference_mode():
                obs, _, term, trunc, _ = task.step(policy(obs))
            if bool(term[0] or trunc[0]):
                break
            if (i + 1) % every == 0:
                yield r.frame()
    finally:
        r.close()
