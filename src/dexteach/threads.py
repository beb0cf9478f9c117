"""Torch intra-op threads around the simulator's small batched ops.

The env's tensor ops are small (at most a few hundred thousand elements) and run between physics calls that
use every core; letting torch's OpenMP pool parallelise them only makes its worker threads spin against
MuJoCo's threads (measured: env throughput fell to ~30% of the raw ceiling with 2 torch threads, ~90% with
1). So the env runs its ops on one thread and restores the caller's setting; toggling costs ~µs.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch


@contextlib.contextmanager
def num_threads(n: int) -> Iterator[None]:
    """Run the enclosed torch ops on ``n`` intra-op threads, then restore the caller's setting."""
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
