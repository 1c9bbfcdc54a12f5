"""Reading the TOML data files people edit (designs, coil systems, scenarios): every way a
file can be bad becomes one TwinError line naming the file and what to fix."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ValidationError

from twin.errors import TwinError, validation_message

Schema = TypeVar("Schema", bound=BaseModel)


def load_data(path: Path, schema: type[Schema], what: str) -> tuple[Schema, bytes]:
    """The validated contents of a TOML file, and its raw bytes (for hashing)."""
    try:
        data = path.read_bytes()
        raw = tomllib.loads(data.decode())
    except FileNotFoundError:
        raise TwinError(f"{what} file {path} does not exist — check the path") from None
    except (OSError, UnicodeDecodeError) as error:
        raise TwinError(f"{what} file {path} cannot be read: {error}") from None
    except tomllib.TOMLDecodeError as error:
        raise TwinError(f"{what} file {path} is not valid TOML: {error}") from None
    try:
        return schema.model_validate(raw), data
    except ValidationError as error:
        raise TwinError(validation_message(error, path)) from None
