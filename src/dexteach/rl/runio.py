"""Run-directory I/O that needs torch: atomic checkpoints, RNG states, provenance and the metrics writer.

File names, JSON and metrics reads, atomic text writes and the trainer's lock belong to `dexteach.rundir`.

Checkpoints are written to a temporary file in the same folder and moved into place with ``os.replace``, so a
kill at any moment leaves either the old or the new checkpoint, never a torn one. A checkpoint holds only
tensors and plain Python values (numpy arrays are stored as tensors, see `pack`), so it is read with
``torch.load(weights_only=True)``: a crafted file cannot run code, and no allow-list of other types is needed.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import random
import re
import subprocess
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dexteach import rundir
from dexteach.errors import DexteachError
from dexteach.proc import pid_alive

CHECKPOINT = rundir.CHECKPOINT
POLICIES = "policies"  # RUN_DIR/policies/iteration_<N>.pt: the policies `LogConfig.keep_every` keeps


def kept_policy(run_dir: str | Path, iteration: int) -> Path:
    """Where the policy kept at `iteration` lives (`LogConfig.keep_every`)."""
    return Path(run_dir) / POLICIES / f"iteration_{int(iteration)}.pt"
NDARRAY = "__ndarray__"  # marks a numpy array stored as a tensor by `pack`
_TMP = re.compile(r"^\..+\.tmp(\d+)$")  # atomic writes' temp names (`rundir.tmp_name`): .NAME.tmp<PID>


def atomic_torch_save(obj: Any, path: str | Path) -> None:
    """torch.save to `path` via tmp + os.replace; a failed write (full disk) leaves `path` as it was, in one line."""
    path = Path(path)
    tmp = rundir.tmp_name(path)
    try:
        torch.save(obj, tmp)
        os.replace(tmp, path)
    except (OSError, RuntimeError) as exc:  # torch reports a full disk as RuntimeError("... failed writing ...")
        tmp.unlink(missing_ok=True)
        why = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:160]
        kept = "the previous one is kept (free disk space, then --resume)" if path.exists() else "none was written"
        raise DexteachError(f"cannot write {path} ({why}); {kept}") from None
    except BaseException:  # a signal mid-write: no temp file is left behind
        tmp.unlink(missing_ok=True)
        raise


def save_checkpoint(state: dict[str, Any], path: str | Path) -> None:
    """Write a trainer checkpoint atomically, numpy arrays packed as tensors (see `pack`)."""
    atomic_torch_save(pack(state), path)


def pack(value: Any) -> Any:
    """`value` with numpy arrays as ``{NDARRAY: tensor}`` and numpy scalars as Python numbers (safe to load)."""
    if isinstance(value, np.ndarray):
        return {NDARRAY: torch.from_numpy(np.ascontiguousarray(value).copy())}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: pack(v) for k, v in value.items()}
    if isinstance(value, list):
        return [pack(v) for v in value]
    if isinstance(value, tuple):
        return tuple(pack(v) for v in value)
    return value


def unpack(value: Any) -> Any:
    """Inverse of `pack`."""
    if isinstance(value, dict):
        if set(value) == {NDARRAY} and isinstance(value[NDARRAY], torch.Tensor):
            return value[NDARRAY].numpy()
        return {k: unpack(v) for k, v in value.items()}
    if isinstance(value, list):
        return [unpack(v) for v in value]
    if isinstance(value, tuple):
        return tuple(unpack(v) for v in value)
    return value


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:200]


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a trainer checkpoint safely (``weights_only=True``: tensors and plain values only).

    Raises DexteachError with one line naming the file for anything else: empty, truncated, random bytes,
    a pickle that asks for other objects (a crafted file's code is refused, never run), a wrong layout.
    """
    path = Path(path)
    if not path.is_file():
        raise DexteachError(f"{path}: no checkpoint file")
    if path.stat().st_size == 0:
        raise DexteachError(f"{path}: empty checkpoint file")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        text = str(exc)
        found = re.search(r"Unsupported global: GLOBAL ([\w.]+)", text)
        if found:
            hint = " (an old dexteach checkpoint with numpy arrays? see docs/learning.md)" * ("numpy" in found[1])
            raise DexteachError(f"{path}: refused: the checkpoint asks to load a Python object ({found[1]}), "
                                f"which could run code; only tensors and plain values are allowed{hint}") from None
        detail = re.search(r"WeightsUnpickler error:\s*(.+)", text)
        why = detail[1].strip() if detail else _first_line(exc)
        raise DexteachError(f"{path}: not a checkpoint (unpickling failed: {why[:120]})") from None
    except (RuntimeError, EOFError, OSError, ValueError, zipfile.BadZipFile, KeyError, IndexError) as exc:
        raise DexteachError(f"{path}: not a readable checkpoint, truncated or corrupt ({_first_line(exc)})") from None
    if not isinstance(state, dict):
        raise DexteachError(f"{path}: not a dexteach checkpoint (holds a {type(state).__name__}, not a dict)")
    need = {"iteration": int, "ppo": dict}
    for key, typ in need.items():
        if not isinstance(state.get(key), typ):
            raise DexteachError(f"{path}: not a dexteach checkpoint ({key!r} missing or not a {typ.__name__})")
    if not isinstance(state["ppo"].get("policy"), dict):
        raise DexteachError(f"{path}: not a dexteach checkpoint (no policy weights under 'ppo')")
    return unpack(state)


def load_policy_weights(module: torch.nn.Module, weights: dict[str, Any], path: str | Path) -> None:
    """``module.load_state_dict(weights)`` with one clear line when the names or shapes do not fit."""
    own = module.state_dict()
    missing = sorted(set(own) - set(weights))
    extra = sorted(set(weights) - set(own))
    if missing or extra:
        raise DexteachError(f"{path}: the policy weights do not fit this run's network "
                            f"(missing {missing[:3]}, unexpected {extra[:3]})")
    for name, tensor in own.items():
        got = weights[name]
        if not isinstance(got, torch.Tensor) or got.shape != tensor.shape:
            shape = tuple(got.shape) if isinstance(got, torch.Tensor) else type(got).__name__
            raise DexteachError(f"{path}: the policy weights do not fit this run's network ({name}: "
                                f"{shape} in the file, {tuple(tensor.shape)} here; another net size or task?)")
        if got.is_floating_point() and not bool(torch.isfinite(got).all()):
            raise DexteachError(f"{path}: the policy weights hold NaN or inf ({name}): a diverged or damaged "
                                "checkpoint, refused")
    module.load_state_dict(weights)


def clean_stale_tmp(run_dir: str | Path) -> list[Path]:
    """Remove ``.NAME.tmp<PID>`` files of atomic writes whose process is gone; returns what was removed.

    Looks in the dir and in its `POLICIES` folder (a kill while a kept policy was written leaves one there).
    """
    removed = []
    run_dir = Path(run_dir)
    dirs = [d for d in (run_dir, run_dir / POLICIES) if d.is_dir()]
    for p in (p for d in dirs for p in d.iterdir()):
        m = _TMP.match(p.name)
        if m and p.is_file() and int(m.group(1)) != os.getpid() and not pid_alive(int(m.group(1))):
            p.unlink(missing_ok=True)
            removed.append(p)
    return removed


def seed_everything(seed: int) -> None:
    """Seed python, numpy and torch."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def rng_state() -> dict[str, Any]:
    """The global RNG states of python, numpy, torch (CPU and CUDA when present); tuples, arrays, tensors."""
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
    """One JSON line per iteration in the run's metrics file (`rundir.METRICS`), plus TensorBoard scalars when enabled.

    `purge_step` (a resume: the checkpoint's iteration + 1) makes TensorBoard drop the events logged at that step
    and later by the killed run. A file that does not end with a newline (a torn last line) gets one first, so
    the next record starts on a fresh line.
    """

    def __init__(self, run_dir: str | Path, tensorboard: bool = True, purge_step: int | None = None):
        self.path = rundir.metrics_path(run_dir)
        self._file = self.path.open("ab+")
        self._file.seek(0, os.SEEK_END)
        if self._file.tell() > 0:
            self._file.seek(-1, os.SEEK_END)
            if self._file.read(1) != b"\n":
                self._file.write(b"\n")
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter  # slow import: only when wanted

            self._tb = SummaryWriter(str(Path(run_dir) / rundir.TB), purge_step=purge_step)

    def offset(self) -> int:
        """Bytes written so far (stored in checkpoints to truncate the file on resume)."""
        self._file.flush()
        return self._file.seek(0, os.SEEK_END)

    def write(self, metrics: dict[str, Any]) -> None:
        """Append `metrics` (non-finite floats become null) and mirror numeric leaves to TensorBoard."""
        self._file.write((json.dumps(_clean(metrics)) + "\n").encode())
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
