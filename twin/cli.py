"""The `twin` command line: SI inside, mm and degrees printed at this edge."""

from __future__ import annotations

import json
import signal
import sys
import warnings
from collections.abc import Callable
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import mujoco
import typer

from twin.bench.cli import app as bench_app
from twin.errors import TwinError
from twin.field.cli import app as field_app
from twin.phantoms.cli import app as phantom_app

app = typer.Typer(no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)
app.add_typer(bench_app, name="bench", help="Benchmarks that print their figures (and --json).")
app.add_typer(field_app, name="field", help="The PaCMag coil field: fit, validate, map.")
app.add_typer(phantom_app, name="phantom", help="Phantoms: import your own mesh.")

JsonFlag = Annotated[bool, typer.Option("--json", help="Print machine-readable JSON.")]


@app.command()
def design(
    name_or_file: Annotated[str, typer.Argument(help="long, short, combined, or a .toml file")],
    as_json: JsonFlag = False,
) -> None:
    """Print the design report of a notched tube (paper Eqs. 1-6)."""
    from twin.design import load_design
    from twin.design.report import design_report, format_report

    report = design_report(load_design(name_or_file))
    typer.echo(json.dumps(report, indent=2) if as_json else format_report(report))
    for warning in report["warnings"]:
        typer.echo(f"warning: {warning}", err=True)


@app.command()
def run(
    scenarios: Annotated[list[Path] | None, typer.Argument(help="Scenario files.")] = None,
    run_all: Annotated[bool, typer.Option("--all", help="Every scenario in scenarios/.")] = False,
    out: Annotated[Path, typer.Option(help="Output folder, one sub-folder per scenario.")] = Path(
        "out"
    ),
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
    replay: Annotated[
        Path | None,
        typer.Option(help="A recorded rehearsal (twin view): run its scenario with its commands."),
    ] = None,
) -> None:
    """Run scenarios headless; write metrics.json, timeseries.csv, plots and report.md."""
    from twin import atomic
    from twin.paths import SCENARIOS
    from twin.scenario.run import prepare, run_prepared
    from twin.scenario.table import table_two

    paths = list(scenarios or [])
    if run_all:
        paths += sorted(SCENARIOS.glob("*.toml"))
    if not paths and replay is None:
        raise TwinError("no scenario given — name scenario files, use --all or --replay FILE")
    prepared = [prepare(path) for path in paths]  # every input error before any output
    if replay is not None:
        prepared.append(prepare(replay, replay=True))
    names = [p.scenario.name for p in prepared]
    twice = next((n for n in names if names.count(n) > 1), None)
    if twice is not None:  # the second would replace the first's folder
        raise TwinError(
            f"two of the scenarios are named '{twice}' and would write the same folder "
            f"{out / twice} — give each its own name (or name each file once)"
        )
    with atomic.output_folder(out):
        for p in prepared:
            atomic.check_replaceable(out / p.scenario.name, "folder", overwrite=False)
        results = []
        for p in prepared:
            result = run_prepared(p, out, progress)
            results.append(result)
            typer.echo(f"{result.scenario.name}: report {result.folder / 'report.md'}")
            for problem in result.metrics["health"]["problems"]:
                typer.echo(f"warning: {result.scenario.name}: {problem}", err=True)
            for failure in result.failures:
                typer.echo(f"FAILED {result.scenario.name}: {failure}", err=True)
        if run_all:
            atomic.write_text(out / "table2.md", table_two(results))
            typer.echo(f"table: {out / 'table2.md'}")
    if any(r.failures for r in results):
        raise typer.Exit(1)


class SweepBackend(StrEnum):
    local = "local"
    ray = "ray"


@app.command()
def sweep(
    sweep_file: Annotated[
        Path, typer.Argument(help="Sweep file: a base scenario and the values to vary.")
    ],
    out: Annotated[
        Path, typer.Option(help="Folder for results.csv/.parquet, summary.md and each run's.")
    ],
    backend: Annotated[
        SweepBackend, typer.Option(help="A process pool here, or Ray tasks.")
    ] = SweepBackend.local,
    workers: Annotated[
        int | None, typer.Option(min=1, help="Processes on this machine (default: its cores).")
    ] = None,
    address: Annotated[
        str | None, typer.Option(help="Ray cluster address; without it a local Ray starts.")
    ] = None,
    resume: Annotated[
        bool, typer.Option("--resume", help="Skip runs that completed in --out before.")
    ] = False,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
) -> None:
    """Run a scenario many times with values varied; one row of metrics per run."""
    from twin.sweep.results import CSV, FINISHED, SUMMARY
    from twin.sweep.run import run_sweep

    try:
        outcome = run_sweep(sweep_file, out, backend.value, workers, address, resume, progress)
    except KeyboardInterrupt:  # the runs finished are in the table; say how to go on
        typer.echo(f"stopped: rerun with --resume --out {out} to run what is left", err=True)
        raise
    bad = [row for row in outcome.rows if row["status"] not in FINISHED]
    unhealthy = [row for row in outcome.rows if row["status"] == "unhealthy"]
    missed = [row for row in outcome.rows if row["status"] == "missed"]
    for row in unhealthy:
        typer.echo(f"warning: {row['run']}: {row['reason']}", err=True)
    for row in missed:
        typer.echo(f"missed {row['run']}: {row['reason']}", err=True)
    for row in bad:
        typer.echo(f"FAILED {row['run']} ({row['status']}): {row['reason']}", err=True)
    ok = len(outcome.rows) - len(bad) - len(unhealthy) - len(missed)
    typer.echo(
        f"{outcome.plan.name}: {ok} of {len(outcome.rows)} runs ok"
        + (f", {len(unhealthy)} unhealthy" if unhealthy else "")
        + (f", {len(missed)} missed a tolerance or target" if missed else "")
        + (f" ({outcome.skipped} finished before)" if outcome.skipped else "")
        + f"; results {out / CSV}, summary {out / SUMMARY}"
    )
    if bad:
        raise typer.Exit(1)


@app.command()
def calibrate(
    measurements: Annotated[Path, typer.Argument(help="CSV of held fields and measured tips.")],
    scenario: Annotated[Path, typer.Option(help="The scenario whose model is calibrated.")],
    out: Annotated[Path, typer.Option(help="Output folder (written whole, or not at all).")],
    fit: Annotated[
        str,
        typer.Option(
            help="Keys to fit, comma-separated; also magnet_offset_mm and fibre_twist_deg "
            "(from the fibre's wavelengths in the file)."
        ),
    ] = "stiffness_scale,moment_scale,base_tilt_deg",
) -> None:
    """Fit the twin's model to measured tips, shapes and fibre readings.

    Default: the stiffness and moment scales, the base tilt; optional: magnet offset, twist."""
    import math

    from twin.calibration.fit import key_value
    from twin.calibration.run import run_calibration

    keys = tuple(key.strip() for key in fit.split(",") if key.strip())
    result, m, calibrated = run_calibration(measurements, scenario, keys, out)
    before, after = result.before.tip_errors(m), result.after.tip_errors(m)
    for key in result.keys:
        value = key_value(result.parameters, key)
        typer.echo(f"{key} = {value:.4f} ± {result.sigma[key]:.4f} (1σ)")
    typer.echo(
        f"tip error RMS {1e3 * math.sqrt((before**2).mean()):.3f} mm -> "
        f"{1e3 * math.sqrt((after**2).mean()):.3f} mm over {m.rows} rows "
        f"({result.evaluations} model evaluations, {result.seconds:.2f} s)"
    )
    typer.echo(f"calibrated scenario: {calibrated}")
    for problem in result.problems:
        typer.echo(f"warning: calibration: {problem}", err=True)
    if result.problems:
        raise typer.Exit(1)


@app.command()
def view(
    scenario: Annotated[
        Path | None, typer.Argument(help="A scenario file to play; free steering without.")
    ] = None,
    port: Annotated[int, typer.Option(help="Port; the next free one if it is taken.")] = 8080,
    host: Annotated[
        str, typer.Option(help="Address to bind; 0.0.0.0 makes it reachable from the network.")
    ] = "127.0.0.1",
    phantom: Annotated[
        str | None,
        typer.Option(help="Rehearse navigating a phantom (a shipped one's name or a folder)."),
    ] = None,
    placement: Annotated[
        str | None, typer.Option(help="With --phantom: where it lies (default: horizontal).")
    ] = None,
    target: Annotated[
        str | None, typer.Option(help="With --phantom: the target steered for first.")
    ] = None,
) -> None:
    """Serve the interactive browser viewer: the same sim loop, steered live (Ctrl-C stops).

    A navigation scenario or --phantom is a rehearsal: steer by hand or hand to the autopilot."""
    from twin.viewer.app import Start, serve

    if phantom is not None and scenario is not None:
        raise TwinError("give a scenario file or --phantom, not both")
    if phantom is None and (placement is not None or target is not None):
        raise TwinError("--placement and --target choose within --phantom — add --phantom NAME")
    serve(Start(scenario, phantom, placement, target), host, port)


def main() -> None:
    # Terminated, a run cleans up as an interrupted one does: no temporary folder is left.
    signal.signal(signal.SIGTERM, _interrupt)
    sys.exit(run_cli(sys.argv[1:]))


_SIGNALLED: list[int] = []  # the signal that ended the command, if one did


def _interrupt(signum: int, frame: object) -> None:
    _SIGNALLED.append(signum)
    raise KeyboardInterrupt


def _held(previous: Callable[[str], None] | None) -> Callable[[str], None]:
    """MuJoCo's warnings as the CLI's held-back warnings, not printed raw mid-run and
    appended to a MUJOCO_LOG.TXT in the user's folder; the runs count them in their health."""

    def warn(message: str) -> None:
        warnings.warn(f"MuJoCo: {' '.join(message.split())}", RuntimeWarning, stacklevel=1)
        if previous is not None:
            previous(message)

    return warn


def run_cli(args: list[str]) -> int:
    """The one error boundary: any expected failure becomes one line on stderr and exit 2.

    Library warnings are held back: printed as one line each after a successful command,
    dropped when the command fails (the error line says all that matters)."""
    command = typer.main.get_command(app)
    _SIGNALLED.clear()
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_held(previous))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            # Without standalone mode the library returns an exit status instead of exiting;
            # a Ctrl-C (KeyboardInterrupt) comes back as its status 130.
            code = command.main(args=args, prog_name="twin", standalone_mode=False)
        except typer.Exit as done:
            return done.exit_code
        except (typer.Abort, KeyboardInterrupt):
            code = 130
        except typer.TyperException as usage:  # the CLI library's usage errors
            message = usage_message(usage)
            if message:  # no-args help was printed already
                typer.echo(f"error: {message}", err=True)
            return usage.exit_code
        except TwinError as error:
            return fail(str(error))
        except OSError as error:
            where = f" {error.filename}" if error.filename else ""
            return fail(f"cannot use{where}: {error.strerror or error}")
        except MemoryError:
            return fail("out of memory — ask for fewer points, samples or a shorter run")
        finally:
            mujoco.set_mju_user_warning(previous)
    if code == 130:  # what it wrote is already cleaned up; its warnings do not matter now
        if signal.SIGTERM in _SIGNALLED:  # as the shell reports a terminated command
            typer.echo("terminated", err=True)
            return 128 + signal.SIGTERM
        typer.echo("aborted", err=True)
        return 130
    for line in dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught):
        typer.echo(f"warning: {line}", err=True)
    return code if isinstance(code, int) else 0


def fail(message: str) -> int:
    typer.echo(f"error: {' '.join(message.split())}", err=True)
    return 2


def usage_message(error: typer.TyperException) -> str:
    """A usage error on one line, naming the valid choices where the library did not."""
    message = " ".join(error.format_message().split())
    ctx = getattr(error, "ctx", None)
    if ctx is None or not message:
        return message
    message = message.removesuffix(".")
    if message.startswith("No such command") and hasattr(ctx.command, "list_commands"):
        message += f" — valid commands: {', '.join(ctx.command.list_commands(ctx))}"
    elif message.startswith("No such option"):
        options = [o for p in ctx.command.params for o in p.opts if o.startswith("-")]
        message = message.split(" (")[0] + f" — valid options: {', '.join(options)}"
    else:  # a missing argument, a value of the wrong kind
        message += f" — see {ctx.command_path} --help"
    return f"{ctx.command_path}: {message}"


if __name__ == "__main__":
    main()
