"""Run-directory I/O: atomic checkpoints, RNG states, provenance and the metrics writers.

Checkpoints are written to a temporary file in the same folder and moved into place with ``os.replace``, so a
kill at any moment leaves either the old or the new checkpoint, never a torn one.
"""

from __future__ import annotations

import json
import math
import os
import random
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import torch

CHECKPOINT = "checkpoint.pt"


def atomic_torch_save(obj: Any, path: str | Path) -> None:
    """torch.save to `path` via tmp + os.replace."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write text to `path` via tmp + os.replace."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint written by the trainer (full unpickling: only load files you trust)."""
    return torch.load(path, map_location="cpu", weights_only=False)


def seed_everything(seed: int) -> None:
    """Seed python, numpy and torch."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def rng_state() -> dict[str, Any]:
    """The global RNG states of python, numpy, torch (CPU and CUDA when present)."""
    state = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Inverse of `rng_state`."""
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def git_commit() -> str:
    """``<sha>[-dirty]`` of the checkout this package runs from, or 'unknown'."""
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain"], cwd=here, capture_output=True, text=True, timeout=5
        ).stdout.strip()
        return sha + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


class MetricsWriter:
    """One JSON line per iteration in RUN_DIR/metrics.jsonl, plus TensorBoard scalars when enabled."""

    def __init__(self, run_dir: str | Path, tensorboard: bool = True):
        self.path = Path(run_dir) / "metrics.jsonl"
        self._file = self.path.open("a")
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter  # slow import: only when wanted

            self._tb = SummaryWriter(str(Path(run_dir) / "tb"))

    def write(self, metrics: dict[str, Any]) -> None:
        """Append `metrics` (non-finite floats become null) and mirror numeric leaves to TensorBoard."""
        self._file.write(json.dumps(_clean(metrics)) + "\n")
        self._file.flush()
        if self._tb is None:
            return
        step = int(metrics["iteration"])
        for key, value in metrics.items():
            if isinstance(value, dict):
                for sub, v in value.items():
                    if isinstance(v, int | float) and math.isfinite(v):
                        self._tb.add_scalar(f"{key}/{sub}", v, step)
            elif isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
                self._tb.add_scalar(f"train/{key}", value, step)
        for event in metrics.get("events", []):
            self._tb.add_text("events", json.dumps(event), step)

    def close(self) -> None:
        """Flush and close both writers."""
        self._file.close()
        if self._tb is not None:
            self._tb.close()
