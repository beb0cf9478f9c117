"""The one exception type the CLI turns into a single readable line and a non-zero exit."""

from __future__ import annotations

from collections.abc import Iterable


class DexteachError(Exception):
    """A user-facing error: bad input, a bad file, a bad config value. Its message is one line."""


def check_choice(name: str, value: object, choices: Iterable[object]) -> None:
    """Raise a `DexteachError` naming the valid choices when ``value`` is not one of them."""
    choices = list(choices)
    if value not in choices:
        valid = ", ".join(repr(c) for c in choices)
        raise DexteachError(f"unknown {name} {value!r}; valid choices: {valid}")
