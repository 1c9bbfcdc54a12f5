"""The sweep file (TOML), validated strictly, and its expansion into runs.

A sweep names a base scenario and the values to vary: grids (every combination of the listed
values) and seeded random samples (uniform or log-uniform ranges). Keys are scenario keys in
dotted form (`mismatch.stiffness_scale`, `phantom.0.position_mm`). Each run's scenario is the
base file's table with the run's values put in, validated by the scenario schema and built, so
a bad combination refuses the whole sweep before anything runs.
"""

from __future__ import annotations

import contextlib
import copy
import itertools
import math
import re
import sys
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field, ValidationError, field_validator, model_validator
from tqdm import tqdm

from twin.datafile import load_data
from twin.errors import NAME_PATTERN, TwinError, validation_message
from twin.paths import SCENARIOS
from twin.scenario.build import build_loop
from twin.scenario.schema import Scenario, _Strict
from twin.sweep.pool import one_thread_each, process_pool

Value = bool | int | float | str
KEY = re.compile(r"[A-Za-z_]\w*(\.(?:[A-Za-z_]\w*|\d+))*")
DottedKey = Annotated[str, Field(max_length=200)]  # checked by `_dotted`, with a clearer message
Range = Annotated[list[float], Field(min_length=2, max_length=2)]
MAX_RUNS = 100_000
# A sweep of more runs than this per worker checks them in a process pool: its workers take
# ~2 s to start, one closed-loop run's check ~0.25 s (a 200-run sweep: 50 s alone, 27 s on 2).
POOLED_CHECKS = 8


def _dotted(table: object) -> object:
    """TOML reads `mismatch.stiffness_scale = ...` as a nested table: flatten it back to the
    dotted keys, so quoted and bare keys mean the same."""
    if not isinstance(table, dict):
        return table  # the field's own validation names what is wrong
    flat: dict[str, object] = {}
    for key, value in table.items():
        nested = _dotted(value) if isinstance(value, dict) else None
        if isinstance(nested, dict):
            entries = {f"{key}.{inner}": v for inner, v in nested.items()}
        elif not KEY.fullmatch(key):
            raise ValueError(f"'{key}' is not a dotted scenario key (like mismatch.seed)")
        else:
            entries = {key: value}
        twice = next((k for k in entries if k in flat), None)
        if twice is not None:  # bare and quoted spellings of one key: one would be lost
            raise ValueError(f"'{twice}' is given twice (quoted and bare) — give it once")
        flat |= entries
    return flat


def _values(table: object) -> object:
    """A grid's values are one scenario value each: a number, a string or a boolean."""
    table = _dotted(table)
    for key, values in table.items() if isinstance(table, dict) else ():
        for value in values if isinstance(values, list) else ():
            scalar = isinstance(value, bool | int | float | str)
            if not scalar or (isinstance(value, float) and not math.isfinite(value)):
                raise ValueError(
                    f"{key}: give a list of finite numbers, strings or booleans (got {value!r})"
                )
    return table


class Random(_Strict):
    """`count` draws, each sampling every key of `uniform` and `log_uniform` ([low, high])."""

    count: Annotated[int, Field(ge=1, le=MAX_RUNS)]
    seed: Annotated[int, Field(ge=0, lt=2**32)]
    uniform: dict[DottedKey, Range] = Field(default_factory=dict)
    log_uniform: dict[DottedKey, Range] = Field(default_factory=dict)

    _flatten = field_validator("uniform", "log_uniform", mode="before")(_dotted)

    @model_validator(mode="after")
    def _ranges(self) -> Random:
        if not self.uniform and not self.log_uniform:
            raise ValueError("give at least one key in uniform or log_uniform")
        for key in self.uniform.keys() & self.log_uniform.keys():
            raise ValueError(f"'{key}' is in both uniform and log_uniform — keep one")
        for table, ranges in (("uniform", self.uniform), ("log_uniform", self.log_uniform)):
            for key, (low, high) in ranges.items():
                if not low < high:
                    raise ValueError(f"{table}.{key}: give [low, high] with low < high")
                if table == "log_uniform" and low <= 0:
                    raise ValueError(f"log_uniform.{key}: a log range needs low > 0")
        return self

    def draws(self) -> list[dict[str, float]]:
        """The samples, deterministic by seed; drawn key by key, so adding a key leaves the
        earlier keys' values as they were."""
        rng = np.random.default_rng(self.seed)
        columns = {
            key: rng.uniform(low, high, self.count) for key, (low, high) in self.uniform.items()
        }
        for key, (low, high) in self.log_uniform.items():
            columns[key] = np.exp(rng.uniform(math.log(low), math.log(high), self.count))
        return [{key: float(v[k]) for key, v in columns.items()} for k in range(self.count)]

    def keys(self) -> list[str]:
        return [*self.uniform, *self.log_uniform]


class SweepFile(_Strict):
    # the base scenario: a path beside this file, or in the repository's scenarios/
    scenario: Annotated[str, Field(min_length=1, max_length=4096)]
    # default: the file's stem
    name: Annotated[str, Field(pattern=NAME_PATTERN, max_length=80)] | None = None
    grid: dict[DottedKey, Annotated[list[Value], Field(min_length=1, max_length=MAX_RUNS)]] = Field(
        default_factory=dict
    )
    random: Random | None = None

    _flatten = field_validator("grid", mode="before")(_values)

    @model_validator(mode="after")
    def _something_to_vary(self) -> SweepFile:
        if not self.grid and self.random is None:
            raise ValueError("nothing to vary — add a [grid] or a [random] table")
        randoms = self.random.keys() if self.random else []
        for key in self.grid.keys() & set(randoms):
            raise ValueError(f"'{key}' is both in [grid] and in [random] — vary it in one")
        if "name" in self.keys():
            raise ValueError("the sweep names each run (from its own name) — do not vary 'name'")
        runs = math.prod(len(values) for values in self.grid.values())
        runs *= self.random.count if self.random else 1
        if runs > MAX_RUNS:
            raise ValueError(f"the sweep has {runs} runs, more than {MAX_RUNS} — vary fewer values")
        return self

    def keys(self) -> list[str]:
        return [*self.grid, *(self.random.keys() if self.random else [])]

    def combinations(self) -> list[dict[str, Value]]:
        """Every grid combination (the first key varying slowest) with every random draw."""
        grid = [
            dict(zip(self.grid, values, strict=True))
            for values in itertools.product(*self.grid.values())
        ]
        draws: list[dict[str, float]] = self.random.draws() if self.random else [{}]
        return [{**g, **d} for g in grid for d in draws]


@dataclass(frozen=True)
class Run:
    name: str  # the run's scenario name: it names its output folder
    values: dict[str, Value]
    scenario: Scenario


@dataclass(frozen=True)
class Plan:
    path: Path  # the sweep file
    name: str
    base: Path  # the base scenario file
    keys: list[str]  # the keys the sweep sets, in the order TOML reads them
    runs: list[Run]

    def varying(self) -> list[str]:
        """The keys that take more than one value (a one-value grid only sets a key; 1 and
        1.0 are one value: a key's list has one type, the scenario's)."""
        return [k for k in self.keys if len({run.values[k] for run in self.runs}) > 1]


def load_plan(path: Path, workers: int = 1, progress: bool = False) -> Plan:
    """The sweep's runs, each validated and built (on `workers` processes, when there are
    many): any bad input is raised here."""
    sweep = load_data(path, SweepFile, "sweep")[0]
    name = sweep.name or sweep_name(path)
    base = base_scenario(path, sweep.scenario)
    raw = tomllib.loads(load_data(base, Scenario, "scenario")[1].decode())  # the base is valid
    # Unpadded: a sweep grown past 10 runs keeps its runs' names, so --resume finds them
    # (zero-padded, x-3 became x-03 and nothing was reused).
    runs = [
        validated_run(path, f"{name}-{k}", values, raw)
        for k, values in enumerate(sweep.combinations())
    ]
    check_builds(path, runs, workers, progress)
    return Plan(path, name, base, sweep.keys(), runs)


def sweep_name(path: Path) -> str:
    if re.fullmatch(NAME_PATTERN, path.stem) and len(path.stem) <= 80:
        return path.stem
    raise TwinError(f'sweep file {path}: its file name cannot name runs — add name = "..."')


def base_scenario(path: Path, given: str) -> Path:
    """The base scenario: a path as given, beside the sweep file, or in the repo's scenarios/."""
    where = Path(given)
    for candidate in (where,) if where.is_absolute() else (path.parent / where, SCENARIOS / where):
        if candidate.exists():
            return candidate
    raise TwinError(
        f"sweep file {path}: scenario '{given}' is neither beside it nor in {SCENARIOS} "
        "— check the path"
    )


def validated_run(path: Path, name: str, values: dict[str, Value], raw: dict[str, Any]) -> Run:
    where = _where(path, name, values)
    table = copy.deepcopy(raw)
    for key, value in values.items():
        put(table, key, value, where)
    table["name"] = name
    try:
        scenario = Scenario.model_validate(table)
    except ValidationError as error:
        raise TwinError(validation_message(error, where, Scenario)) from None
    return Run(name, values, scenario)


def _where(path: Path, name: str, values: dict[str, Value]) -> str:
    return f"sweep file {path}: run {name} ({describe(values)})"


def put(table: dict[str, Any], key: str, value: Value, where: str) -> None:
    """Set a dotted key in a scenario's table, making the sections it names; a number indexes
    an array of tables (`phantom.0.placement`)."""
    node: Any = table
    parts = key.split(".")
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        at = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise TwinError(f"{where}: '{key}': {at} is not one of the {len(node)} entries")
            part_key: int | str = int(part)
        elif isinstance(node, dict):
            part_key = part
            if not last:
                node.setdefault(part, {})
        else:
            raise TwinError(f"{where}: '{key}': {'.'.join(parts[:depth])} is a value, not a table")
        if last:
            node[part_key] = value
        else:
            node = node[part_key]


def check_builds(path: Path, runs: list[Run], workers: int, progress: bool) -> None:
    """Build every run's loop (`build_problem`), in a process pool when the runs are many;
    the first run, in the plan's order, that cannot be built refuses the sweep."""
    bad: tuple[Run, str] | None = None
    with contextlib.ExitStack() as stack:
        bar = stack.enter_context(
            tqdm(
                total=len(runs),
                desc="checking",
                unit="run",
                file=sys.stderr,
                disable=not progress,
                dynamic_ncols=True,
                leave=False,
            )
        )
        pool = None
        problems: Iterator[str | None] = map(build_problem, runs)
        if workers > 1 and len(runs) > POOLED_CHECKS * workers:
            stack.enter_context(one_thread_each())
            pool = stack.enter_context(process_pool(workers))
            problems = pool.map(build_problem, runs)
        for run, problem in zip(runs, problems, strict=True):
            if problem is not None:
                bad = run, problem
                if pool is not None:  # the checks in flight finish, the queued ones are dropped
                    pool.shutdown(cancel_futures=True)
                break
            bar.update()
    if bad is not None:
        run, problem = bad
        raise TwinError(f"{_where(path, run.name, run.values)}: {problem}")


def build_problem(run: Run) -> str | None:
    """Why the run's loop cannot be built, or None: what only the built parts can check (fields
    the coils make, rates at whole physics steps, targets the tube can reach). The fibre's
    calibration is simulation, not a check, and takes seconds per closed-loop run: the check
    skips it, the run does it."""
    scenario = run.scenario
    quick = scenario.model_copy(
        update={"sensors": scenario.sensors.model_copy(update={"calibrate_fbg": False})}
    )
    try:
        build_loop(quick)
    except TwinError as error:
        return str(error)
    return None


def describe(values: dict[str, Value], keys: list[str] | None = None) -> str:
    """`key=value, ...` for messages and reports (of `keys` only, if given)."""
    return ", ".join(
        f"{key}={value:.6g}" if isinstance(value, float) else f"{key}={value!r}"
        for key, value in values.items()
        if keys is None or key in keys
    )
