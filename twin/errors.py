"""The one error type that reaches the user as a single line and exit status 2."""

from __future__ import annotations

from pathlib import Path
from typing import TypeGuard, get_args

from pydantic import BaseModel, ValidationError

# what a name that becomes a folder may be (a scenario's, a sweep's)
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]*$"


class TwinError(Exception):
    """Bad input: the message names what is wrong and how to fix it, on one line."""


def validation_message(
    error: ValidationError, source: str | Path, schema: type[BaseModel] | None = None
) -> str:
    """One line naming the first offending field of a pydantic validation failure, as the
    file spells it (with `schema`, a tagged union's tag is left out of the key)."""
    errors = error.errors()
    # a misspelt key is reported twice: unknown as written, missing as meant — name the first
    first = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    loc = first["loc"] if schema is None else _as_written(first["loc"], schema)
    field = ".".join(str(part) for part in loc) or "(top level)"
    kind = first["type"]
    if kind == "extra_forbidden":
        return f"{source}: unknown key '{field}' — remove it or check its spelling"
    if kind == "missing":
        return f"{source}: missing key '{field}' — add it"
    context = first.get("ctx", {})
    if kind in ("union_tag_invalid", "union_tag_not_found"):  # a table's `kind` (the tag)
        tag = field + "." + context["discriminator"].strip("'")  # pydantic quotes it
        if kind == "union_tag_not_found":
            return f"{source}: missing key '{tag}' — add it"
        return f"{source}: '{tag}' is {context['tag']!r}, not one of {context['expected_tags']}"
    if kind == "too_short" and not first["input"]:
        least = context["min_length"]
        return f"{source}: '{field}' is empty — give it at least {least} value{'s' * (least > 1)}"
    if kind == "string_pattern_mismatch" and context.get("pattern") == NAME_PATTERN:
        return (
            f"{source}: '{field}' = {first['input']!r} must start with a letter or digit and "
            "hold only letters, digits, '_', '.' and '-' (it names a folder)"
        )
    message = " ".join(first["msg"].split())
    if kind == "value_error":  # our own cross-field checks name their keys
        where = f"{field}: " if first["loc"] else ""
        return f"{source}: {where}{message.removeprefix('Value error, ')}"
    given = _shorten(repr(first.get("input")))
    return f"{source}: '{field}' {message[:1].lower()}{message[1:]} (got {given})"


def _as_written(loc: tuple[int | str, ...], schema: type[BaseModel]) -> tuple[int | str, ...]:
    """pydantic puts a tagged union's tag into the location (`control.trajectory.nope` for
    `[control] kind = "trajectory"`, `nope = 1`): follow `schema` along it and drop the tags."""
    kept: list[int | str] = []
    model: type[BaseModel] | None = schema
    parts = iter(loc)
    for part in parts:
        kept.append(part)
        field = (
            model.model_fields.get(part) if model is not None and isinstance(part, str) else None
        )
        if field is None:
            model = None
        elif isinstance(field.discriminator, str):
            tag = next(parts, None)
            model = next(
                (m for m in get_args(field.annotation) if tag in _tags(m, field.discriminator)),
                None,
            )
        else:
            model = field.annotation if _is_model(field.annotation) else None
    return tuple(kept)


def _tags(model: object, key: str) -> tuple[object, ...]:
    return get_args(model.model_fields[key].annotation) if _is_model(model) else ()


def _is_model(annotation: object) -> TypeGuard[type[BaseModel]]:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def _shorten(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"
