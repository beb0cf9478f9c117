"""Training progress: a tqdm bar on a terminal, plain periodic lines anywhere else (a log file, a pipe).

tqdm redraws its bar with carriage returns, which fill a log with fragments; off a terminal a line such as
``train: iteration 120/1000 (12%), 1340 steps/s, reward 41.2, subtask 1, 0:01:30 elapsed, eta 0:11:00`` is
printed every `every_s` seconds instead, and once at the end.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from datetime import timedelta
from typing import Any, TextIO

from tqdm import tqdm


class Progress:
    """Progress of iterations ``initial..total``; the clock starts here, so create it after any start-up BC."""

    def __init__(self, total: int, initial: int, enabled: bool, every_s: float = 30.0,
                 stream: TextIO | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        self.stream, self.clock = (sys.stderr if stream is None else stream), clock
        self.total, self.initial, self.done, self.every_s = total, initial, initial, every_s
        self.enabled = enabled
        self.tty = enabled and bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = self.last = clock()
        self.fields: dict[str, Any] = {}
        self.bar = tqdm(total=total, initial=initial, desc="train", file=self.stream) if self.tty else None

    def update(self, **fields: Any) -> None:
        """One more iteration done; `fields` (steps_s, reward, subtask) are shown next to it."""
        self.done += 1
        self.fields = fields
        if self.bar is not None:
            self.bar.set_postfix(**fields)
            self.bar.update(1)
        elif self.enabled and (now := self.clock()) - self.last >= self.every_s:
            self._line(now)

    def _line(self, now: float) -> None:
        self.last = now
        elapsed = now - self.t0
        ran = self.done - self.initial
        eta = "-" if ran <= 0 else str(timedelta(seconds=round(elapsed / ran * (self.total - self.done))))
        extra = "".join(f", {k} {v}" for k, v in self.fields.items())
        pct = 100 * self.done / max(self.total, 1)
        print(f"train: iteration {self.done}/{self.total} ({pct:.0f}%){extra}, "
              f"{timedelta(seconds=round(elapsed))} elapsed, eta {eta}", file=self.stream, flush=True)

    def close(self) -> None:
        """Close the bar, or print the last plain line."""
        if self.bar is not None:
            self.bar.close()
        elif self.enabled and self.done > self.initial:
            self._line(self.clock())
