"""Reading the TOML data files people edit (designs, coil systems, scenarios): every way a
file can be bad becomes one TwinError line naming the file and what to fix."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ValidationError

from twin.errors import TwinError, validation_message

Schema = TypeVar("Schema", bound=BaseModel)
MAX_BYTES = 1 << 20  # no data file of ours comes near a megabyte


def load_data(path: Path, schema: type[Schema], what: str) -> tuple[Schema, bytes]:
    """The validated contents of a TOML file, and its raw bytes (for hashing)."""
    data = read_bytes(path, what)
    try:
        raw = tomllib.loads(data.decode())
    except UnicodeDecodeError as error:
        raise TwinError(f"{what} file {path} is not UTF-8 text: {error.reason}") from None
    except tomllib.TOMLDecodeError as error:
        raise TwinError(f"{what} file {path} is not valid TOML: {error}") from None
    except (ValueError, RecursionError, MemoryError) as error:
        # tomllib's own limits: integers over 4300 digits, nesting deeper than the stack
        raise TwinError(f"{what} file {path} cannot be parsed: {_reason(error)}") from None
    try:
        return schema.model_validate(raw), data
    except ValidationError as error:
        raise TwinError(validation_message(error, path)) from None


def read_bytes(path: Path, what: str, max_bytes: int = MAX_BYTES) -> bytes:
    """A data file's bytes, refusing what cannot be one (a folder, a device, a huge file)."""
    try:
        if not path.is_file():
            kind = "does not exist" if not path.exists() else "is not a regular file"
            raise TwinError(f"{what} file {path} {kind} — check the path")
        if path.stat().st_size > max_bytes:
            raise TwinError(
                f"{what} file {path} is over {max_bytes >> 20} MiB — is it the right file?"
            )
        return path.read_bytes()
    except OSError as error:
        raise TwinError(f"{what} file {path} cannot be read: {error.strerror}") from None


def _reason(error: BaseException) -> str:
    if isinstance(error, RecursionError):
        return "nested too deeply"
    if isinstance(error, MemoryError):
        return "too large"
    if "digits" in str(error):
        return f"an integer has more than {sys.get_int_max_str_digits()} digits"
    return str(error).split("\n")[0]
