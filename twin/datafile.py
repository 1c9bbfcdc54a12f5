"""Reading the TOML data files people edit (designs, coil systems, scenarios): every way a
file can be bad becomes one TwinError line naming the file and what to fix."""

from __future__ import annotations

import csv
import math
import sys
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np
from pydantic import BaseModel, ValidationError

from twin.errors import TwinError, validation_message

Schema = TypeVar("Schema", bound=BaseModel)
Header = TypeVar("Header")
MAX_BYTES = 1 << 20  # no data file of ours comes near a megabyte


def load_data(path: Path, schema: type[Schema], what: str) -> tuple[Schema, bytes]:
    """The validated contents of a TOML file, and its raw bytes (for hashing)."""
    data = read_bytes(path, what)
    try:
        # utf-8-sig: an editor that saves a byte-order mark still saves TOML
        raw = tomllib.loads(data.decode("utf-8-sig"))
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
        raise TwinError(validation_message(error, path, schema)) from None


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


@dataclass(frozen=True)
class NumberTable:
    """A CSV file of numbers as read: its header and its values."""

    data: bytes  # the file's bytes (for hashing)
    header: list[str]  # column names, stripped
    values: np.ndarray  # (rows, columns)
    # Each row's line in the file, which messages name it by (comments and blank lines count)
    lines: tuple[int, ...]

    def columns(self, names: tuple[str, ...]) -> np.ndarray:
        return self.values[:, [self.header.index(name) for name in names]]


def read_number_table(
    path: Path,
    what: str,
    max_bytes: int,
    max_rows: int,
    row: str,
    columns: Callable[[list[str]], Header],
) -> tuple[NumberTable, Header]:
    """A `what` CSV (a header row, then one row of numbers per `row`; blank lines and
    lines starting with '#' skipped), and what `columns` makes of its header (it refuses a
    header it cannot use — first, as a wrong header also makes every row the wrong length).
    A file without rows, a row of the wrong length or a cell that is not a finite number is
    refused in one line naming the row and column; a row is named by its line in the file."""
    data = read_bytes(path, what, max_bytes=max_bytes)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise TwinError(f"{what} file {path} is not UTF-8 text: {error.reason}") from None
    numbered = [
        (number, line)
        for number, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.startswith("#")
    ]
    if not numbered:
        raise TwinError(f"{path} is empty — give a header row and one row per {row}")
    reader = csv.reader(line for _, line in numbered)
    header = [name.strip() for name in next(reader)]
    if len(header) == 1 and (separator := _other_separator(header[0])):
        raise TwinError(
            f"{path}: its columns are separated by {separator}, not commas — save it as "
            "comma-separated CSV"
        )
    named = columns(header)
    rows = list(reader)
    lines = tuple(number for number, _ in numbered[1:])
    if not rows:
        raise TwinError(f"{path} has a header but no rows — add one row per {row}")
    if len(rows) > max_rows:
        raise TwinError(f"{path} has {len(rows)} rows, more than {max_rows} — thin them out")
    values = np.empty((len(rows), len(header)))
    for k, (r, cells) in enumerate(zip(lines, rows, strict=True)):
        if len(cells) != len(header):
            raise TwinError(
                f"{path} row {r} has {len(cells)} values for {len(header)} columns — "
                "one value per column"
            )
        for c, cell in enumerate(cells):
            try:
                value = float(cell)
            except ValueError:
                raise TwinError(
                    f"{path} row {r}, column {header[c]}: '{cell.strip()}' is not a number"
                ) from None
            if not math.isfinite(value):
                raise TwinError(
                    f"{path} row {r}, column {header[c]}: {cell.strip()} is not finite — "
                    "drop the row or measure it again"
                )
            values[k, c] = value
    return NumberTable(data, header, values, lines), named


def _other_separator(header: str) -> str:
    """The separator a one-column header shows it was written with, if not a comma (a
    spreadsheet set to a locale that writes decimal commas saves ';')."""
    for separator, name in ((";", "semicolons"), ("\t", "tabs"), ("|", "bars")):
        if separator in header:
            return name
    return ""


# m: positions a data file gives in mm that all lie this close together were written in
# metres (read as mm they shrink 1000×, into the reach and workspace checks' blind spot);
# real measurements under bending fields, or over a workspace, spread by tens of mm
MIN_SPREAD = 1e-3


def check_spread(path: Path, points: np.ndarray, what: str) -> None:
    """Refuse `points` (n, 3) in m, read from the mm columns of `path`, that lie within
    MIN_SPREAD of each other: most likely metres."""
    spread = float(np.ptp(points, axis=0).max())
    if len(points) > 1 and spread == 0:
        raise TwinError(
            f"{path}: the {len(points)} {what} are all the same point — give measurements "
            "at different positions"
        )
    if len(points) > 1 and spread < MIN_SPREAD:
        raise TwinError(
            f"{path}: the {len(points)} {what} lie within {1e3 * spread:.3g} mm of each other "
            "— positions must be in mm (these look like metres)"
        )


def check_repeats(path: Path, rows: np.ndarray, lines: tuple[int, ...], what: str) -> None:
    """Refuse a row that repeats an earlier one's `what` (the columns in `rows`): a fit
    would count it twice, and a held-out score could test it on the row it was fitted to."""
    first: dict[tuple[float, ...], int] = {}
    for again, row in enumerate(map(tuple, rows.tolist())):
        original = first.setdefault(row, again)
        if original != again:
            raise TwinError(
                f"{path} row {lines[again]} repeats row {lines[original]}'s {what} — average "
                "repeated readings into one row"
            )
