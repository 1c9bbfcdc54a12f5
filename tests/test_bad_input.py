"""Bad input never costs data, never prints a traceback and never passes for good input.

Every case runs the real command line in-process through its one error boundary
(`twin.cli.run_cli`): an exception that escapes it fails the test with its traceback. Each
case must exit 2 with exactly one line on stderr, and leave the files around it byte for
byte as they were."""

from __future__ import annotations

import errno
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from twin.cli import _interrupt, run_cli
from twin.paths import CALIBRATION, DESIGNS, SCENARIOS

OPEN = (SCENARIOS / "vertical_square_15mT.toml").read_text()
CLOSED = (SCENARIOS / "closed_line_rig_100Hz.toml").read_text()
NAVIGATION = (SCENARIOS / "heart_targets.toml").read_text()


def snapshot(folder: Path) -> dict[str, bytes | str]:
    """Every entry under `folder`: file contents, or the kind of a non-file."""
    tree: dict[str, bytes | str] = {}
    for path in sorted(folder.rglob("*")):
        key = str(path.relative_to(folder))
        if path.is_symlink():
            tree[key] = f"link to {os.readlink(path)}"
        elif path.is_file():
            tree[key] = path.read_bytes()
        else:
            tree[key] = "folder" if path.is_dir() else "other"
    return tree


def refused(capsys: pytest.CaptureFixture[str], args: list[str], pattern: str) -> str:
    """Run the CLI; it must refuse with one line matching `pattern` on stderr, exit 2."""
    capsys.readouterr()
    status = run_cli(args)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert status == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert re.search(pattern, lines[0]), lines[0]
    return lines[0]


def edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


# (name, scenario text, what the one line must name)
SCENARIO_CASES = [
    ("dotdot name", edit(OPEN, 'name = "vertical_square_15mT"', 'name = ".."'), "'name'"),
    ("dot name", edit(OPEN, 'name = "vertical_square_15mT"', 'name = "."'), "'name'"),
    # it printed the regular expression
    (
        "path name",
        edit(OPEN, 'name = "vertical_square_15mT"', 'name = "a/b"'),
        "'name' = 'a/b' must start with a letter or digit and hold only letters, digits",
    ),
    ("long name", edit(OPEN, 'name = "vertical_square_15mT"', f'name = "{"a" * 300}"'), "'name'"),
    ("string int", edit(OPEN, "magnets = 2", 'magnets = "2"'), "'magnets'"),
    ("bool int", edit(OPEN, "magnets = 2", "magnets = true"), "'magnets'"),
    ("float int", edit(OPEN, "magnets = 2", "magnets = 2.0"), "'magnets'"),
    ("string float", edit(OPEN, "duration_s = 43", 'duration_s = "1.5"'), "'duration_s'"),
    ("bool seed", OPEN + "[mismatch]\nseed = true\n", "'mismatch.seed'"),
    ("negative seed", OPEN + "[mismatch]\nseed = -1\n", "'mismatch.seed'"),
    ("far magnets", OPEN + "[mismatch]\nmagnet_offset_mm = 9\n", "'mismatch.magnet_offset_mm'"),
    ("model magnets", OPEN + "[model]\nmagnet_offset_mm = -6\n", "'model.magnet_offset_mm'"),
    ("model twist", OPEN + "[model]\nfibre_twist_deg = 200\n", "'model.fibre_twist_deg'"),
    ("open twist", OPEN + "[model]\nfibre_twist_deg = 20\n", "reads no fibre"),
    ("nan angle", edit(OPEN, 'shape = "square"', 'shape = "line"\nline_angle_deg = nan'), "angle"),
    ("inf field", edit(OPEN, "B_max_mT = 15", "B_max_mT = inf"), "B_max_mT"),
    ("nan settle", edit(OPEN, "settle_s = 3", "settle_s = nan"), "settle_s"),
    ("nan paper", edit(OPEN, "dx = 0.8", "dx = nan"), "paper.dx"),
    ("short run", edit(OPEN, "duration_s = 43", "duration_s = 2"), "duration_s"),
    ("tick-less run", edit(OPEN, "duration_s = 43", "duration_s = 0.01"), "control period"),
    ("sensors open", OPEN + "[sensors]\nfbg_noise_pm = 5\n", r"\[sensors\]"),
    ("fusion open", OPEN + "[fusion]\nposition_fbg_mm = 5\n", r"\[fusion\]"),
    ("closed tol open", edit(OPEN, "[tolerances]", "[tolerances]\ntracking_error_mm = 1"), "track"),
    ("field too big", edit(OPEN, "B_max_mT = 15", "B_max_mT = 900"), "B_max_mT"),
    ("outside workspace", edit(OPEN, "amplitude_mm = 10", "amplitude_mm = 60"), "amplitude_mm"),
    ("fast control", edit(OPEN, "control_hz = 10", "control_hz = 1000"), "control_hz"),
    ("unknown key", edit(OPEN, "magnets = 2", "magnets = 2\nmagnetz = 3"), "'magnetz'"),
    # as the file spells it: not 'control.trajectory.nope' (pydantic's tag in the location)
    (
        "unknown control key",
        edit(OPEN, 'shape = "square"', 'shape = "square"\nnope = 1'),
        "unknown key 'control.nope'",
    ),
    (
        "unknown closed key",
        edit(CLOSED, "settle_s = 5", "settle_s = 5\nnope = 1"),
        "unknown key 'control.nope'",
    ),
    # pydantic's own words named the tag and printed the table, cut off
    (
        "misspelt control kind",
        edit(CLOSED, 'kind = "closed_loop"', 'kind = "closedloop"'),
        "'control.kind' is 'closedloop', not one of 'trajectory', 'field', 'currents', "
        "'closed_loop', 'navigation'$",
    ),
    ("no control kind", edit(CLOSED, 'kind = "closed_loop"', ""), "missing key 'control.kind'"),
    ("bool calibrate", edit(CLOSED, "[sensors]", '[sensors]\ncalibrate_fbg = "no"'), "calibr"),
    ("nan twist", edit(CLOSED, "fbg_twist_deg = 15", "fbg_twist_deg = nan"), "fbg_twist_deg"),
    ("inf twist rate", edit(CLOSED, "= 0.3", "= inf"), "fbg_twist_rate"),
    ("nan drift", edit(CLOSED, "= 0.02", "= nan"), "temperature_drift"),
    ("bad window", edit(CLOSED, "[sensors]", "[sensors]\nfbg_dropouts_s = [[3, 2]]"), "start"),
    ("late window", edit(CLOSED, "[sensors]", "[sensors]\nfbg_dropouts_s = [[3, 99]]"), "after"),
    ("nan window", edit(CLOSED, "[sensors]", "[sensors]\nfbg_dropouts_s = [[nan, 2]]"), "dropout"),
    ("huge max field", edit(CLOSED, "settle_s = 5", "settle_s = 5\nmax_field_mT = 1000"), "max_f"),
    # the coils make 52-95 mT at the heart's entry: 500 mT ran 30 s saturated, every target missed
    (
        "huge autopilot field",
        edit(NAVIGATION, "field_mT = 50 ", "field_mT = 500 "),
        "control.field_mT = 500 mT: on the way to target 'A' the coils make at most",
    ),
    # the metrics merged the two into one target, reached or not
    (
        "twice the same target",
        edit(NAVIGATION, 'targets = ["A", "B", "C"]', 'targets = ["A", "B", "A"]'),
        "control.targets names 'A' twice",
    ),
    (
        "hold longer than the run",
        edit(NAVIGATION, 'targets = ["A", "B", "C"]', 'targets = ["A"]\nreached_hold_s = 40'),
        r"control.reached_hold_s \(40 s\) is longer than the run \(30 s\)",
    ),
    # both ran 30 s and missed every target with nothing wrong in their health
    (
        "phantom facing away",
        edit(NAVIGATION, 'placement = "horizontal"', 'placement = "vertical"'),
        "the phantom's entry on the way to target 'A' faces 90° off the tube's axis",
    ),
    (
        "phantom behind the tip",
        edit(NAVIGATION, 'placement = "horizontal"', "position_mm = [-60, 0, 0]"),
        "the tube's tip at rest is 6.9 mm past the phantom's entry .* outside the lumen",
    ),
    # each ran as if the other were not there, with a healthy report
    (
        "overlapping phantoms",
        edit(NAVIGATION, 'targets = ["A", "B", "C"]', 'targets = ["A"]\nphantom = "heart"')
        + '[[phantom]]\nname = "artery"\nplacement = "horizontal"\n',
        "phantoms 'heart' and 'artery' overlap at",
    ),
    ("far centre", edit(CLOSED, "centre_mm = [-10, -10]", "centre_mm = [-70, 0]"), "centre_mm"),
    ("huge gain", edit(CLOSED, "kp_Nm_per_rad_s = 2.5e-3", "kp_Nm_per_rad_s = 10"), "kp_Nm"),
    ("fast vision", edit(CLOSED, "[sensors]", "[sensors]\nvision_rate_hz = 5000"), "vision_rate"),
    ("deep nesting", OPEN + "deep = " + "[" * 5000 + "]" * 5000 + "\n", "parsed|nested"),
    ("huge integer", edit(OPEN, "magnets = 2", f"magnets = {'9' * 5000}"), "magnets|digits"),
    ("not toml", OPEN + "[[[", "not valid TOML"),
    ("not utf-8", "name = \udcff", "UTF-8"),
    ("empty", "", "missing key"),
    # it said: missing key 'configuration'
    ("a design file", (DESIGNS / "long.toml").read_text(), "is a design file .*, not a scenario"),
    (
        "currents beyond the amplifiers",
        'name = "amps"\nmanipulator = "long"\nconfiguration = "vertical"\nmagnets = 2\n'
        'duration_s = 2\n[rates]\ncontrol_hz = 10\n[control]\nkind = "currents"\n'
        "points = [[0, 0, 0, 0], [2, 40, 0, 0]]\n",
        "row 2: 40 A on pair 1 exceeds its 20 A limit",
    ),
]


@pytest.mark.parametrize(
    ("text", "pattern"), [c[1:] for c in SCENARIO_CASES], ids=[c[0] for c in SCENARIO_CASES]
)
def test_a_bad_scenario_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, pattern: str
) -> None:
    path = tmp_path / "bad.toml"
    path.write_bytes(text.encode("utf-8", "surrogateescape"))
    (tmp_path / "out" / "earlier").mkdir(parents=True)
    (tmp_path / "out" / "earlier" / "result.txt").write_text("a user's earlier result")
    before = snapshot(tmp_path)
    refused(capsys, ["run", str(path), "--out", str(tmp_path / "out")], pattern)
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize(
    ("args", "pattern"),
    [
        (["frobnicate"], "No such command 'frobnicate' — valid commands: design, run"),
        (["run", "--bogus"], "--bogus — valid options: --all, --out"),
        (["view", "--port", "abc"], "'--port'.* — see twin view --help$"),
        (["design"], "Missing argument 'name_or_file' — see twin design --help$"),
        (["field", "fit", "--out"], "--out"),
        (["field", "fit", "--probe-noise-mT", "nan", "--out", "x.json"], "--probe-noise-mT"),
        (["field", "fit", "--position-error-mm", "inf", "--out", "x.json"], "--position-error"),
        (["field", "fit"], "--replace-shipped"),
        (["field", "validate", "--points", "100000000000"], "--points"),
        (["run"], "no scenario"),
        (["run", "missing.toml"], "does not exist"),
        (["run", "."], "not a regular file"),
        (["design", "nosuch"], "unknown design"),
        (["field", "fit", "--hold-out", "0.5", "--out", "x.json"], "--measurements"),
        (
            ["field", "fit", "--measurements", "p.csv", "--points", "5", "--out", "x.json"],
            "--points shape synthetic probes",
        ),
    ],
)
def test_usage_errors_are_one_line_naming_the_argument(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    args: list[str],
    pattern: str,
) -> None:
    monkeypatch.chdir(tmp_path)
    shipped = snapshot(CALIBRATION)
    refused(capsys, args, pattern)
    assert snapshot(tmp_path) == {}
    assert snapshot(CALIBRATION) == shipped


def test_two_scenarios_of_one_name_are_refused_before_either_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """They would write one folder: the second run would replace the first's results."""
    (tmp_path / "a.toml").write_text(OPEN)
    (tmp_path / "b.toml").write_text(edit(OPEN, "duration_s = 43", "duration_s = 40"))
    args = ["run", str(tmp_path / "a.toml"), str(tmp_path / "b.toml")]
    before = snapshot(tmp_path)
    refused(capsys, [*args, "--out", str(tmp_path / "out")], "named 'vertical_square_15mT'")
    assert snapshot(tmp_path) == before


def test_a_scenario_saved_with_a_byte_order_mark_reads_as_without(tmp_path: Path) -> None:
    from twin.scenario.schema import load_scenario

    (tmp_path / "plain.toml").write_text(OPEN)
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + OPEN.encode())
    assert load_scenario(tmp_path / "bom.toml") == load_scenario(tmp_path / "plain.toml")


def test_a_scenario_name_never_replaces_what_twin_did_not_write(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A folder of the user's where the scenario's output would go is refused, not wiped."""
    path = tmp_path / "s.toml"
    path.write_text(OPEN)
    mine = tmp_path / "out" / "vertical_square_15mT"
    mine.mkdir(parents=True)
    (mine / "notes.txt").write_text("mine")
    before = snapshot(tmp_path)
    refused(capsys, ["run", str(path), "--out", str(tmp_path / "out")], "not written by twin")
    assert snapshot(tmp_path) == before


def test_a_rerun_keeps_what_the_user_added_to_or_changed_in_twins_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(OPEN)
    args = ["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]
    assert run_cli(args) == 0
    folder = tmp_path / "out" / "vertical_square_15mT"
    (folder / "notes.txt").write_text("mine")
    before = snapshot(tmp_path)
    refused(capsys, args, "notes.txt, which twin did not write")
    assert snapshot(tmp_path) == before
    (folder / "notes.txt").unlink()
    (folder / "report.md").write_text("my edits")
    before = snapshot(tmp_path)
    refused(capsys, args, "report.md, changed since twin wrote it")
    assert snapshot(tmp_path) == before
    (folder / "report.md").unlink()
    assert run_cli(args) == 0  # what is left is all twin's: replaced
    assert (folder / "report.md").read_text().startswith("# vertical_square_15mT")


def test_a_file_the_user_adds_while_a_rerun_runs_is_kept_and_so_are_the_runs_outputs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The folder was checked when the run began, and replaced whole at its end: a file put
    into it meanwhile was deleted, with exit status 0."""
    path = tmp_path / "quick.toml"
    path.write_text(edit(OPEN, "duration_s = 43", "duration_s = 6"))
    out = tmp_path / "out"
    args = ["run", str(path), "--out", str(out), "--no-progress"]
    assert run_cli(args) == 0
    folder = out / "vertical_square_15mT"

    def add_a_file_once_running() -> None:
        while not list(out.glob(".*.tmp")):  # the rerun is writing its replacement
            time.sleep(0.01)
        (folder / "notes.txt").write_text("mine")

    threading.Thread(target=add_a_file_once_running, daemon=True).start()
    line = refused(capsys, args, "notes.txt, which twin did not write")
    assert f"outputs are in {out / 'vertical_square_15mT-2'} instead" in line
    assert (folder / "notes.txt").read_text() == "mine"
    assert (out / "vertical_square_15mT-2" / "report.md").is_file()


def test_a_file_of_twins_the_user_put_their_own_in_place_of_is_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["field", "map", "--currents", "20,0,0", "--out", str(tmp_path / "m")]
    assert run_cli(args) == 0
    mine = tmp_path / "m" / "B.png"
    mine.unlink()
    mine.write_bytes(b"my own figure")
    before = snapshot(tmp_path)
    refused(capsys, args, "changed since twin wrote it")
    assert snapshot(tmp_path) == before
    mine.unlink()  # and a user's file beside where B.png goes: neither map is written
    (tmp_path / "m" / "gradB.png").unlink()
    (tmp_path / "m" / "gradB.png").write_bytes(b"mine too")
    before = snapshot(tmp_path)
    refused(capsys, args, "gradB.png")
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("kind", ["user file", "fifo", "link", "folder"])
def test_field_fit_writes_only_where_twin_may(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    target = tmp_path / "cal.json"
    if kind == "user file":
        target.write_text("{}")
    elif kind == "fifo":
        os.mkfifo(target)
    elif kind == "link":
        (tmp_path / "elsewhere.json").write_text("precious")
        target.symlink_to(tmp_path / "elsewhere.json")
    else:
        target.mkdir()
    before = snapshot(tmp_path)
    refused(capsys, ["field", "fit", "--points", "20", "--out", str(target)], "cal.json")
    assert snapshot(tmp_path) == before


def test_an_output_folder_that_is_a_file_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(OPEN)
    (tmp_path / "out").write_text("not a folder")
    before = snapshot(tmp_path)
    refused(capsys, ["run", str(path), "--out", str(tmp_path / "out" / "x")], "out")
    assert snapshot(tmp_path) == before


def test_a_full_disk_is_one_line_and_leaves_nothing_behind(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """ENOSPC while the run writes its report: one line naming the file and the reason; the
    temporary folder is gone and the earlier result is untouched."""
    path = tmp_path / "s.toml"
    path.write_text(
        'name = "full"\nconfiguration = "vertical"\nmagnets = 2\nduration_s = 0.5\n'
        '[control]\nkind = "field"\npoints = [[0, 5, 0, -10]]\n'
    )
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "earlier.txt").write_text("a user's earlier result")
    before = snapshot(tmp_path)
    real_write_text = Path.write_text

    def full_disk(self: Path, *args: object, **kwargs: object) -> int:
        if self.name == "report.md":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return real_write_text(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(Path, "write_text", full_disk)
    line = refused(capsys, ["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"], "")
    assert "report.md" in line and "No space left on device" in line
    assert snapshot(tmp_path) == before


def test_mujoco_warnings_become_held_warnings_not_a_log_in_the_users_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """MuJoCo's own handler prints mid-run and appends to MUJOCO_LOG.TXT wherever twin runs;
    the CLI turns them into its held one-line warnings, and gives the handler back."""
    import warnings

    import mujoco
    import numpy as np

    from twin.cli import _held

    monkeypatch.chdir(tmp_path)
    previous = mujoco.get_mju_user_warning()
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    data = mujoco.MjData(model)
    data.qpos[0] = np.nan
    mujoco.set_mju_user_warning(_held(None))
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            mujoco.mj_step(model, data)
    finally:
        mujoco.set_mju_user_warning(previous)
    assert [str(w.message) for w in caught] == [
        "MuJoCo: Nan, Inf or huge value in QPOS at DOF 0. The simulation is unstable. "
        "Time = 0.0000."
    ]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert run_cli(["design", "long"]) == 0
    assert mujoco.get_mju_user_warning() is previous


@pytest.mark.parametrize(
    ("signum", "code", "said"),
    [(signal.SIGINT, 130, "aborted"), (signal.SIGTERM, 143, "terminated")],
)
def test_an_interrupted_run_says_so_and_leaves_nothing(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    signum: int,
    code: int,
    said: str,
) -> None:
    """The CLI library hands a Ctrl-C back as status 130, which used to pass silently; a
    SIGTERM read as a Ctrl-C (130), and the output folders the run had made stayed."""
    previous = signal.signal(signal.SIGTERM, _interrupt)  # as `twin.cli.main` does
    out = tmp_path / "new" / "deep"

    def interrupt_once_running() -> None:
        while not out.exists():  # the run has begun writing
            time.sleep(0.05)
        time.sleep(1.0)
        os.kill(os.getpid(), signum)

    threading.Thread(target=interrupt_once_running, daemon=True).start()
    try:
        status = run_cli(["run", str(SCENARIOS / "closed_line_rig_100Hz.toml"), "--out", str(out)])
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert status == code
    assert capsys.readouterr().err.strip().splitlines()[-1] == said
    assert not (tmp_path / "new").exists()  # neither the run's folder nor the ones it made


def test_a_run_killed_mid_write_leaves_nothing_the_next_run_does_not_clear(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """SIGKILL runs no cleanup: the killed run's temporary folder stayed for good, and a
    rerun into the same folder left it there beside its own."""
    scenario = tmp_path / "quick.toml"
    scenario.write_text(edit(OPEN, "duration_s = 43", "duration_s = 6"))
    out = tmp_path / "out"
    twin = Path(sys.executable).with_name("twin")
    killed = subprocess.Popen([twin, "run", str(scenario), "--out", str(out)])
    while not list(out.glob(".*.tmp")) and killed.poll() is None:
        time.sleep(0.01)
    killed.kill()
    assert killed.wait() == -signal.SIGKILL
    assert list(out.glob(".*.tmp"))  # what it left
    # a temporary folder whose writer still runs (this test) is not the rerun's to remove
    live = out / f".vertical_square_15mT.{os.getpid()}.abcdefgh.tmp"
    live.mkdir()
    assert run_cli(["run", str(scenario), "--out", str(out)]) == 0
    assert sorted(out.glob(".*.tmp")) == [live]
    assert (out / "vertical_square_15mT" / "report.md").is_file()
