"""Child processes that never outlive their parent (a killed trainer, runner or test leaves no orphan running).

On Linux the child asks the kernel for a signal when its parent dies (``PR_SET_PDEATHSIG``); elsewhere it is a
no-op. Pass `die_with_parent` (or `die_with_parent_by`) as ``preexec_fn`` to ``subprocess.Popen``.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable

_PR_SET_PDEATHSIG = 1


def die_with_parent_by(sig: int = signal.SIGKILL) -> Callable[[], None] | None:
    """A ``preexec_fn`` that makes the child get `sig` when its parent dies (None where unsupported)."""
    if not sys.platform.startswith("linux"):
        return None

    def _set() -> None:  # pragma: no cover - runs in the child between fork and exec
        try:
            import ctypes

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, int(sig))
        except (OSError, AttributeError):
            pass

    return _set


def die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """``preexec_fn``: SIGKILL this child when its parent dies (Linux)."""
    fn = die_with_parent_by(signal.SIGKILL)
    if fn is not None:
        fn()


def pid_alive(pid: int) -> bool:
    """Whether process `pid` exists on this host (someone else's process counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
