"""``dexteach console``: the teacher's browser console for a run dir or an experiment folder."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import tyro

from dexteach.errors import DexteachError


@dataclass
class ConsoleCmd:
    """Watch and steer training in the browser (learning curves, schedule, renders, demos, teacher buttons)."""

    folder: tyro.conf.Positional[Path]
    """A run dir (running or finished) or an experiment folder holding many runs."""
    host: str = "127.0.0.1"
    """Address to serve on (loopback by default); every command from the page carries the token in the printed URL."""
    port: int = 8765
    """Port (0 picks a free one)."""
    max_upload_mb: float = 64.0
    """Largest demo file the page may upload."""
    render_every: int = 50
    """Render the policy again once the checkpoint is this many iterations newer."""

    def run(self) -> int:
        """Serve until Ctrl-C."""
        try:
            from dexteach.console.server import serve
        except ImportError as exc:
            raise DexteachError(f"the console needs its extra: pip install 'dexteach[console]' ({exc})") from None
        if not self.folder.is_dir():
            raise DexteachError(f"not a folder: {self.folder}")
        if not 0 <= self.port <= 65535:
            raise DexteachError("--port must be in 0..65535")
        if self.max_upload_mb <= 0 or self.render_every < 1:
            raise DexteachError("--max-upload-mb must be > 0 and --render-every >= 1")
        serve(self.folder, self.host, self.port, max_upload_mb=self.max_upload_mb, render_every=self.render_every)
        return 0
