"""Hand-tracking sources behind one interface (`HandSource`) and the 60 Hz `Sampler`.

``make_source("replay:FILE" | "scripted" | "leap" | "mediapipe[:CAMERA]")`` builds one from a CLI string.
Device sources import their optional packages only when constructed.
"""

from __future__ import annotations

from dexteach.demos.sources.base import HandSource, Sampler, ThreadedSource
from dexteach.demos.sources.replay import ReplaySource, load_frames, save_npz
from dexteach.demos.sources.scripted import ScriptedSource, open_close
from dexteach.errors import DexteachError, check_choice

__all__ = ["HandSource", "ReplaySource", "Sampler", "ScriptedSource", "ThreadedSource", "load_frames",
           "make_source", "open_close", "save_npz"]

SOURCE_KINDS = ("replay", "scripted", "leap", "mediapipe")


def make_source(spec: str, **kwargs) -> HandSource:
    """Parse ``kind[:arg]``: ``replay:FILE`` (npz or demo HDF5), ``scripted``, ``leap``, ``mediapipe[:CAMERA]``."""
    kind, _, arg = spec.partition(":")
    check_choice("hand source", kind, SOURCE_KINDS)
    if kind == "replay":
        if not arg:
            raise DexteachError("replay source needs a file: 'replay:PATH'")
        return ReplaySource(arg, **kwargs)
    if kind == "scripted":
        return ScriptedSource(**kwargs)
    if kind == "leap":
        from dexteach.demos.sources.leap import LeapSource

        return LeapSource(**kwargs)
    from dexteach.demos.sources.mediapipe import MediaPipeSource

    if arg and not arg.isdigit():
        raise DexteachError(f"mediapipe camera must be an integer index, got {arg!r}")
    return MediaPipeSource(camera=int(arg or 0), **kwargs)
