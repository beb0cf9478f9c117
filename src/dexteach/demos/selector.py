"""Demo-subset selectors: ``demos.hdf5:0`` or ``demos.hdf5:0,2,5`` picks episodes of a demo file by index.

Used wherever a demo file is taken (``train --demos / --replay-demos``, ``teach-cmd add-demos``). A path that
itself contains ``:`` still works: when the whole string names an existing file, it is that file.
"""

from __future__ import annotations

import re
from pathlib import Path

from dexteach.errors import DexteachError

_INDICES = re.compile(r"\d+(,\d+)*")
_LOOKS_LIKE_SELECTOR = re.compile(r"[\d,\s+-]*")  # digits and separators: a selector, maybe mistyped


def parse_demo_spec(spec: str | Path) -> tuple[Path, list[int] | None]:
    """(file, episode indices or None for all) of ``PATH`` or ``PATH:I[,J...]``; bad syntax raises one line."""
    text = str(spec)
    whole = Path(text)
    if whole.exists() or ":" not in text:
        return whole, None
    path, _, sel = text.rpartition(":")
    if not _LOOKS_LIKE_SELECTOR.fullmatch(sel):
        raise DexteachError(f"demos not found: {text} (to pick episodes use PATH:0 or PATH:0,2,5)")
    if not _INDICES.fullmatch(sel):
        raise DexteachError(f"bad episode selector {sel!r} in {text!r}: use PATH:0 or PATH:0,2,5 (episode indices)")
    indices = [int(i) for i in sel.split(",")]
    if len(set(indices)) != len(indices):
        raise DexteachError(f"episode selector {sel!r} in {text!r} repeats an index")
    return Path(path), indices


def spec_exists(spec: str | Path) -> bool:
    """Whether the file part of a demo spec exists (the selector itself is checked when loading)."""
    try:
        return parse_demo_spec(spec)[0].exists()
    except DexteachError:
        return False
