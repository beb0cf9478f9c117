"""Confine request-named paths to the served folder: no ``..``, no absolute paths, no symlinks leading out."""

from __future__ import annotations

from pathlib import Path, PurePosixPath

from dexteach.errors import DexteachError

DEMO_SUFFIXES = (".h5", ".hdf5", ".npz")


def confine(root: Path, rel: str) -> Path:
    """The path `rel` (relative, '/'-separated) inside `root`, resolved; `DexteachError` when it would leave it."""
    if not isinstance(rel, str) or not rel or "\x00" in rel or "\\" in rel:
        raise DexteachError("a relative path inside the run folder is required")
    pure = PurePosixPath(rel)
    if pure.is_absolute() or rel.startswith("~"):
        raise DexteachError(f"absolute paths are not allowed: {rel!r}")
    if ".." in pure.parts:
        raise DexteachError(f"'..' is not allowed in paths: {rel!r}")
    root = root.resolve()
    target = (root / pure).resolve()  # follows symlinks: a link pointing outside fails the check below
    if target != root and root not in target.parents:
        raise DexteachError(f"{rel!r} leads outside the served folder")
    return target


def relative(root: Path, path: Path) -> str:
    """`path` relative to `root` as a '/'-separated string ('.' for the root itself)."""
    rel = path.resolve().relative_to(root.resolve()).as_posix()
    return rel or "."


def demo_files(root: Path, limit: int = 200) -> list[str]:
    """Demo files (.h5, .hdf5, .npz) under `root`, relative, sorted; symlinks that lead out are skipped."""
    root = root.resolve()
    out = []
    for path in sorted(root.rglob("*")):
        if path.suffix.lower() not in DEMO_SUFFIXES or path.name.startswith("."):
            continue
        try:
            resolved = path.resolve()
        except OSError:
            continue
        if root in resolved.parents and resolved.is_file():
            out.append(path.relative_to(root).as_posix())
        if len(out) >= limit:
            break
    return out
