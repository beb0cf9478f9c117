"""Thread counts and wait policies, so that dexteach degrades in proportion to the cores it gets.

Two thread pools share the cores during training: torch's OpenMP pool (the PPO update, policy inference) and
MuJoCo's batch pool (the physics). OpenMP threads that spin while they wait for work burn the time slices the
other pool (or another process on the machine) needs: beside one busy process, a training with libgomp's default
spinning ran at 0.14x of its speed alone (measured; see BENCHMARKS.md "Shared cores"). So:

- `configure_waits` (called when ``dexteach`` is imported, before torch loads libgomp) makes OpenMP threads
  sleep instead of spinning (``OMP_WAIT_POLICY=PASSIVE``), unless the user set a wait policy or a spin count
  (``DEXTEACH_THREADS=off`` leaves the environment untouched);
- the env's small tensor ops run on one torch thread between physics calls (`single_thread`), and the caller's
  setting is restored afterwards (toggling costs ~µs).
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator

_WAIT_VARS = ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")


def configure_waits() -> bool:
    """Make OpenMP waits passive for this process; returns whether it could (torch not imported yet)."""
    if os.environ.get("DEXTEACH_THREADS", "").lower() == "off" or any(v in os.environ for v in _WAIT_VARS):
        return False
    if "torch" in sys.modules:  # libgomp read its settings when torch loaded: too late for this process
        return False
    os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    return True


def available_cores() -> int:
    """CPUs this process may run on (its affinity mask; the CPU count where that is unknown)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def num_threads(n: int) -> Iterator[None]:
    """Run the enclosed torch ops on ``n`` intra-op threads, then restore the caller's setting."""
    import torch

    old = torch.get_num_threads()
    if old == n:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def single_thread() -> contextlib.AbstractContextManager[None]:
    """Run the enclosed torch ops on one intra-op thread."""
    return num_threads(1)
