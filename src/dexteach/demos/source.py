"""Reading a demo spec into `DemoData`: a recorded file of this package or the npz of ``dexteach.rl.demos``.

A spec is ``PATH`` or ``PATH:0,2,5`` (`dexteach.demos.selector`). The learner reads no demo file itself: the
command layer passes these loaders to it (``Trainer(load_demos=...)``, ``rl.control.load_teacher_demos``).
`load_demo_source` is the plain reader (``train --demos``, the console); `load_teacher_file` adds the checks a
file a teacher names mid-run needs, so nothing a teacher types can hang or crash the run: not found, not a
regular file (a FIFO would block the reader), or not demos at all (one line with the parser's reason).
"""

from __future__ import annotations

from pathlib import Path

from dexteach.demos.dataset import load_demos
from dexteach.demos.selector import parse_demo_spec
from dexteach.errors import DexteachError
from dexteach.rl.demos import DemoData, load_npz


def load_demo_source(spec: str | Path) -> DemoData:
    """Load demos from a ``.npz`` (``dexteach.rl.demos``) or anything `load_demos` reads.

    ``spec`` is a path, or ``PATH:0`` / ``PATH:0,2,5`` to keep only those episodes (in that order).
    """
    p, indices = parse_demo_spec(spec)
    if not p.exists():
        raise DexteachError(f"demos not found: {p}")
    data: DemoData = load_npz(p) if p.suffix == ".npz" else load_demos(p)
    return data if indices is None else data.select(indices)


def load_teacher_file(spec: str | Path) -> DemoData:
    """`load_demo_source` of a file named by a teacher: one line for a missing, special or garbage file."""
    p = parse_demo_spec(spec)[0]
    if not p.exists():
        raise DexteachError(f"demo file not found: {p}")
    if not p.is_file():
        raise DexteachError(f"{p} is {'a directory' if p.is_dir() else 'a special file'}, not a demo file")
    try:
        return load_demo_source(spec)
    except DexteachError:
        raise
    except Exception as exc:  # a garbage file can fail in numpy, zipfile or h5py in many ways: all mean "not demos"
        raise DexteachError(f"{p} is not a demo file ({type(exc).__name__}: {' '.join(str(exc).split())})") from None
