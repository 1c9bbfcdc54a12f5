"""A small TOML writer (tomllib only reads): what twin writes back as TOML — a phantom's
`phantom.toml`, a scenario made in memory for a recording — is plain data: tables of
scalars, lists and tables."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def value(v: Any) -> str:
    """One value: a scalar, a list, or an inline table."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)  # round-trips exactly
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} to TOML")


def document(tables: Mapping[str, Any]) -> str:
    """Top-level keys, then `[table]`s (their own tables as `[table.sub]`), then each list
    of tables as `[[table]]`s."""
    lines = [f"{k} = {value(v)}" for k, v in tables.items() if not _table(v) and not _tables(v)]
    for key, table in tables.items():
        if _table(table):
            lines += ["", f"[{key}]"] + [
                f"{k} = {value(v)}" for k, v in table.items() if not _table(v)
            ]
            for sub, subtable in table.items():
                if _table(subtable):
                    lines += ["", f"[{key}.{sub}]"] + [
                        f"{k} = {value(v)}" for k, v in subtable.items()
                    ]
    for key, items in tables.items():
        if _tables(items):
            for item in items:
                lines += ["", f"[[{key}]]"] + [f"{k} = {value(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"


def _table(v: object) -> bool:
    return isinstance(v, Mapping)


def _tables(v: object) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, Mapping) for x in v)
