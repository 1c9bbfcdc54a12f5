"""The `twin` command line: SI inside, mm and degrees printed at this edge."""

from __future__ import annotations

import json
import sys
from typing import Annotated

import typer

from twin.bench.cli import app as bench_app
from twin.errors import TwinError
from twin.field.cli import app as field_app

app = typer.Typer(no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)
app.add_typer(bench_app, name="bench", help="Benchmarks that print their figures (and --json).")
app.add_typer(field_app, name="field", help="The PaCMag coil field: fit, validate, map.")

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


def main() -> None:
    try:
        app()
    except TwinError as error:
        typer.echo(f"error: {error}", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
