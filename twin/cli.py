"""The `twin` command line: SI inside, mm and degrees printed at this edge."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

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
) -> None:
    """Run scenarios headless; write metrics.json, timeseries.csv, plots and report.md."""
    from twin import atomic
    from twin.paths import SCENARIOS
    from twin.scenario.run import prepare, run_prepared
    from twin.scenario.table import table_two

    paths = list(scenarios or [])
    if run_all:
        paths += sorted(SCENARIOS.glob("*.toml"))
    if not paths:
        raise TwinError("no scenario given — name scenario files or use --all")
    prepared = [prepare(path) for path in paths]  # every input error before any output
    atomic.check_writable(out)
    results = []
    for p in prepared:
        result = run_prepared(p, out, progress)
        results.append(result)
        typer.echo(f"{result.scenario.name}: report {result.folder / 'report.md'}")
        if not result.metrics["health"]["ok"]:
            typer.echo(
                f"warning: {result.scenario.name}: numerical trouble, see its health", err=True
            )
        for failure in result.failures:
            typer.echo(f"FAILED {result.scenario.name}: {failure}", err=True)
    if run_all:
        atomic.write_text(out / "table2.md", table_two(results))
        typer.echo(f"table: {out / 'table2.md'}")
    if any(r.failures for r in results):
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
) -> None:
    """Serve the interactive browser viewer: the same sim loop, steered live (Ctrl-C stops)."""
    from twin.viewer.app import serve

    serve(scenario, host, port)


def main() -> None:
    try:
        app()
    except TwinError as error:
        typer.echo(f"error: {error}", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
