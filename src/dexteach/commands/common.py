"""Parsing shared by the command modules: ``KEY=VALUE`` overrides (``--env`` of every command, ``train --cfg``)."""

from __future__ import annotations

import json
from typing import Any

from dexteach.errors import DexteachError


def parse_overrides(pairs: list[str]) -> dict[str, Any]:
    """``["KEY=VALUE", ...]`` as a dict; each VALUE is parsed as JSON, else kept as the string."""
    out = {}
    for p in pairs:
        if "=" not in p:
            raise DexteachError(f"config override {p!r} is not KEY=VALUE")
        k, v = p.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out
