"""`twin bench ...`: one sub-command per stage of the loop; each lives in its own module."""

from __future__ import annotations

import importlib
from typing import Annotated

import typer

app = typer.Typer(no_args_is_help=True)
JsonFlag = Annotated[bool, typer.Option("--json", help="Print machine-readable JSON.")]


def _run(module: str, as_json: bool) -> None:
    importlib.import_module(f"twin.bench.{module}").run(as_json)


@app.command()
def model(as_json: JsonFlag = False) -> None:
    """µs per physics step and real-time factor of every generated model."""
    _run("model", as_json)


@app.command()
def field(as_json: JsonFlag = False) -> None:
    """Fitted field model vs Biot-Savart truth: one point, 1e5 points, one inverse."""
    _run("field", as_json)


@app.command()
def quasistatic(as_json: JsonFlag = False) -> None:
    """Warm and cold equilibrium solves (126 DoF) against scipy fsolve with an FD Jacobian."""
    _run("quasistatic", as_json)


@app.command()
def viewer(as_json: JsonFlag = False) -> None:
    """Viewer cost: scene update per frame, and the sim's real-time factor with it vs without."""
    _run("viewer", as_json)


@app.command()
def loop(as_json: JsonFlag = False) -> None:
    """Closed-loop real-time factor at 6.5 and 100 Hz; one fusion and one control update."""
    _run("loop", as_json)


@app.command()
def phantom(as_json: JsonFlag = False) -> None:
    """Combined tube inserted through the artery at top stage speed: RTF, contacts, depth."""
    _run("phantom", as_json)


@app.command()
def camera(as_json: JsonFlag = False) -> None:
    """Tip camera: render and JPEG ms, headless real-time factor with and without it."""
    _run("camera", as_json)


@app.command()
def navigation(as_json: JsonFlag = False) -> None:
    """Navigation rehearsal headless (planar, spherical; camera on, off) and the dm_env task."""
    _run("navigation", as_json)


@app.command()
def sweep(as_json: JsonFlag = False) -> None:
    """16 short runs serially, on the local pool (2 workers) and on a local Ray: runs/min."""
    _run("sweep", as_json)
