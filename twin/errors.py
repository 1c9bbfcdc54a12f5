"""The one error type that reaches the user as a single line and exit status 2."""

from __future__ import annotations

from pathlib import Path

from pydantic import ValidationError


class TwinError(Exception):
    """Bad input: the message names what is wrong and how to fix it, on one line."""


def validation_message(error: ValidationError, source: str | Path) -> str:
    """One line naming the first offending field of a pydantic validation failure."""
    first = error.errors()[0]
    field = ".".join(str(part) for part in first["loc"]) or "(top level)"
    kind = first["type"]
    if kind == "extra_forbidden":
        return f"{source}: unknown key '{field}' — remove it or check its spelling"
    if kind == "missing":
        return f"{source}: missing key '{field}' — add it"
    message = " ".join(first["msg"].split())
    if kind == "value_error":  # our own cross-field checks name their keys
        where = f"{field}: " if first["loc"] else ""
        return f"{source}: {where}{message.removeprefix('Value error, ')}"
    given = _shorten(repr(first.get("input")))
    return f"{source}: '{field}' {message[:1].lower()}{message[1:]} (got {given})"


def _shorten(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"
