"""`twin sweep`: expansion, refusal of bad combinations, both backends, failures and resume.

The runs are real (a 2.5 s open-loop square, no plots) through the command line's one error
boundary, `twin.cli.run_cli`, on the local pool and on a local Ray."""

from __future__ import annotations

import contextlib
import csv
import http.server
import json
import math
import shutil
import threading
import time
import tomllib
from collections.abc import Callable, Iterator
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from twin.cli import run_cli
from twin.errors import TwinError
from twin.paths import SCENARIOS
from twin.scenario.schema import fingerprint
from twin.sweep import backends, spec
from twin.sweep import run as sweep_run
from twin.sweep.backends import TEST_HOOK, Task
from twin.sweep.results import TIMING
from twin.sweep.spec import SweepFile, load_plan

SWEEP = """
scenario = "vertical_square_10mT.toml"
[grid]
mismatch.stiffness_scale = [1.0, 1.25]
duration_s = [2.5]
"control.settle_s" = [1]
outputs.plots = [false]
[random]
count = 2
seed = 4
log_uniform."mismatch.moment_scale" = [0.7, 1.0]
"""
RUNS = [f"small-{k}" for k in range(4)]


def write_sweep(folder: Path, text: str = SWEEP, name: str = "small") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def sweep(path: Path, out: Path, *flags: str) -> int:
    return run_cli(["sweep", str(path), "--out", str(out), "--no-progress", *flags])


def table(out: Path) -> list[dict[str, object]]:
    return pq.read_table(out / "results.parquet").to_pylist()


def same(a: object, b: object) -> bool:
    nan = isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
    return nan or a == b


@pytest.fixture(scope="module")
def local_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("local")
    assert sweep(write_sweep(folder), folder / "out", "--workers", "2") == 0
    return folder / "out"


def test_expansion_is_the_grid_times_the_draws_and_deterministic_by_seed() -> None:
    text = SWEEP.replace("count = 2", "count = 3").replace("[1.0, 1.25]", "[1.0, 1.25, 1.5]")
    first = SweepFile.model_validate(tomllib.loads(text)).combinations()
    again = SweepFile.model_validate(tomllib.loads(text)).combinations()
    other = SweepFile.model_validate(tomllib.loads(text.replace("seed = 4", "seed = 5")))
    assert first == again and len(first) == 9
    assert [c["mismatch.stiffness_scale"] for c in first] == [1.0] * 3 + [1.25] * 3 + [1.5] * 3
    draws = [c["mismatch.moment_scale"] for c in first[:3]]
    assert [c["mismatch.moment_scale"] for c in first[3:6]] == draws  # every draw per grid point
    assert all(isinstance(d, float) and 0.7 <= d <= 1.0 for d in draws) and len(set(draws)) == 3
    assert [c["mismatch.moment_scale"] for c in other.combinations()[:3]] != draws
    assert all(c["duration_s"] == 2.5 and c["outputs.plots"] is False for c in first)


def test_every_run_gets_its_own_scenario_name_and_values(tmp_path: Path) -> None:
    plan = load_plan(write_sweep(tmp_path))
    assert [run.name for run in plan.runs] == RUNS
    assert [run.scenario.name for run in plan.runs] == RUNS
    assert plan.runs[2].scenario.mismatch.stiffness_scale == 1.25
    assert (
        plan.runs[1].scenario.mismatch.moment_scale == plan.runs[1].values["mismatch.moment_scale"]
    )
    assert plan.varying() == ["mismatch.stiffness_scale", "mismatch.moment_scale"]


@pytest.mark.parametrize(
    ("grid", "key"),
    [
        ("mismatch.stiffness_scale = [1.0, 20]", "mismatch.stiffness_scale"),  # the schema
        ("control.B_max_mT = [10, 900]", "control.B_max_mT"),  # only the built coils can tell
        ("mismatch.stifness_scale = [1.0, 2.0]", "mismatch.stifness_scale"),
    ],
)
def test_a_bad_combination_refuses_the_sweep_in_one_line_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], grid: str, key: str
) -> None:
    text = f'scenario = "vertical_square_10mT.toml"\n[grid]\n{grid}\n'
    path = write_sweep(tmp_path, text, "bad")
    capsys.readouterr()
    assert sweep(path, tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err
    bad = "bad-0" if "stifness" in key else "bad-1"  # the first combination that is wrong
    assert f"run {bad} (" in err and key in err
    assert not (tmp_path / "out").exists()


def test_a_large_sweep_is_checked_in_a_pool_and_refused_by_its_first_bad_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    # 18 runs on 2 workers: checked in a process pool (spec.POOLED_CHECKS); 9-17 cannot be
    # built (the coils cannot make 900 mT), and the first of them in the plan is named.
    text = 'scenario = "vertical_square_10mT.toml"\n[grid]\n"control.B_max_mT" = [10, 900]\n'
    text += f"duration_s = {list(range(4, 13))}\n"
    path = write_sweep(tmp_path, text, "large")
    pools = []
    pool = spec.process_pool

    @contextlib.contextmanager
    def counted(workers: int) -> Iterator[object]:
        pools.append(workers)
        with pool(workers) as opened:
            yield opened

    monkeypatch.setattr(spec, "process_pool", counted)
    capsys.readouterr()
    assert sweep(path, tmp_path / "out", "--workers", "2") == 2
    assert pools == [2]
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "run large-9 (control.B_max_mT=900" in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ('scenario = "vertical_square_10mT.toml"\n', "nothing to vary"),
        ('scenario = "nope.toml"\n[grid]\nduration_s = [2]\n', "'nope.toml' is neither beside"),
        ('scenario = "vertical_square_10mT.toml"\ngird = {}\n', "unknown key 'gird'"),
        ('scenario = "vertical_square_10mT.toml"\n[grid]\nname = ["a"]\n', "do not vary 'name'"),
        (
            'scenario = "vertical_square_10mT.toml"\n[random]\ncount = 2\nseed = 1\n'
            "log_uniform.duration_s = [0, 3]\n",
            "log_uniform.duration_s: a log range needs low > 0",
        ),
        (
            'scenario = "vertical_square_10mT.toml"\n[grid]\nduration_s = []\n',
            "'grid.duration_s' is empty — give it at least 1 value",
        ),
        (
            'scenario = "vertical_square_10mT.toml"\n[grid]\nduration_s = [nan]\n',
            "duration_s: give a list of finite",
        ),
        (
            'scenario = "vertical_square_10mT.toml"\n[grid]\nmismatch.stiffness_scale = [1.0, 1.2]'
            '\n"mismatch.stiffness_scale" = [2.0]\n',
            "'mismatch.stiffness_scale' is given twice",
        ),
    ],
)
def test_a_bad_sweep_file_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, pattern: str
) -> None:
    path = write_sweep(tmp_path, text, "bad")
    capsys.readouterr()
    assert sweep(path, tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and pattern in err, err
    assert not (tmp_path / "out").exists()


@pytest.fixture
def web_server() -> Iterator[str]:
    """HOST:PORT of a plain HTTP server: it answers, but it is not a Ray head."""

    class Quiet(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args: object) -> None:  # stderr is the test's to read
            pass

    server = http.server.HTTPServer(("127.0.0.1", 0), Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"127.0.0.1:{server.server_address[1]}"
    server.shutdown()


@pytest.mark.parametrize(
    ("address", "pattern"),
    [
        ("web", "answers, but not as Ray does"),  # Ray itself waited on it until killed
        ("127.0.0.1:1", "cannot reach the Ray cluster at 127.0.0.1:1"),
        ("head-without-port", "give HOST:PORT"),
    ],
)
def test_an_address_that_is_not_a_ray_head_is_refused_in_seconds(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    web_server: str,
    address: str,
    pattern: str,
) -> None:
    address = web_server if address == "web" else address
    capsys.readouterr()
    start = time.perf_counter()
    assert (
        sweep(write_sweep(tmp_path), tmp_path / "out", "--backend", "ray", "--address", address)
        == 2
    )
    assert time.perf_counter() - start < 20  # the checks time out after 5 s
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and pattern in err, err
    assert not (tmp_path / "out").exists()


def test_a_host_that_never_answers_cannot_be_reached(monkeypatch: pytest.MonkeyPatch) -> None:
    # a connect that times out (a firewalled host) read as "answers, but not as Ray does"
    def silent(*args: object, **kwargs: object) -> None:
        raise TimeoutError("timed out")

    monkeypatch.setattr(backends.socket, "create_connection", silent)
    with pytest.raises(TwinError, match=r"cannot reach the Ray cluster at 10\.255\.255\.1:6379"):
        backends._check_reachable("10.255.255.1:6379")


def test_local_pool_and_ray_give_the_same_table(
    local_out: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A Ray this machine already runs (here named in the environment, as `ray start` does in
    # /tmp/ray) is not joined: a local Ray of the sweep's own starts beside it.
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:1")
    assert sweep(write_sweep(tmp_path), tmp_path / "out", "--backend", "ray", "--workers", "2") == 0
    local, ray = table(local_out), table(tmp_path / "out")
    assert [row["run"] for row in local] == RUNS and [row["status"] for row in local] == ["ok"] * 4
    assert local[0]["tip_error_mm.y.mean"] != local[2]["tip_error_mm.y.mean"]  # values matter
    assert list(local[0]) == list(ray[0])
    for a, b in zip(local, ray, strict=True):
        assert {k: v for k, v in a.items() if k not in TIMING and not same(v, b[k])} == {}
    assert all((tmp_path / "out" / run / "metrics.json").is_file() for run in RUNS)


def test_the_table_is_the_same_rows_as_csv_and_parquet(local_out: Path) -> None:
    with (local_out / "results.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    parquet = table(local_out)
    assert len(rows) == len(parquet) == 4 and list(rows[0]) == list(parquet[0])
    for text, typed in zip(rows, parquet, strict=True):
        for key, value in typed.items():
            cell = text[key]
            if value is None:
                assert cell == ""
            elif isinstance(value, bool) or not isinstance(value, int | float):
                assert cell == str(value)
            else:
                assert same(float(cell), float(value)), key
    assert {"health.ok", "health.problems", "shape_error_mm.mean", "wall_s"} <= set(rows[0])
    summary = (local_out / "summary.md").read_text()
    assert "4 ok, 0 unhealthy, 0 missed, 0 failed, 0 killed" in summary
    assert (local_out / "sweep_mismatch.moment_scale.png").stat().st_size > 1000


def test_a_failed_or_killed_run_costs_only_itself_and_resume_reruns_only_those(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    path, out = write_sweep(tmp_path), tmp_path / "out"
    monkeypatch.setenv(TEST_HOOK, "raise:small-1,exit:small-2")
    assert sweep(path, out, "--workers", "2") == 1
    rows = table(out)
    assert [row["status"] for row in rows] == ["ok", "failed", "killed", "ok"]
    assert "test hook: this run raises" in str(rows[1]["reason"])
    assert "worker process died" in str(rows[2]["reason"])
    assert rows[1]["shape_error_mm.mean"] is None and rows[3]["shape_error_mm.mean"] is not None
    assert [p.name for p in sorted(out.iterdir()) if p.is_dir()] == ["small-0", "small-3"]
    assert not list(out.glob(".small-2.*"))  # the dead worker's half-written folder is gone
    assert "FAILED small-2 (killed)" in capsys.readouterr().err

    # A run that fails where an earlier sweep's run of that name succeeded leaves no folder
    # that would pass for its own.
    monkeypatch.setenv(TEST_HOOK, "raise:small-0")
    shutil.copytree(out, tmp_path / "again")
    assert sweep(path, tmp_path / "again", "--workers", "2") == 1
    assert not (tmp_path / "again" / "small-0").exists()

    # The finished runs would fail now if they ran again: resume must skip them.
    monkeypatch.setenv(TEST_HOOK, "raise:small-0,raise:small-3")
    assert sweep(path, out, "--workers", "2", "--resume") == 0
    resumed = table(out)
    assert [row["status"] for row in resumed] == ["ok"] * 4
    assert resumed[0] == rows[0] and resumed[3] == rows[3]
    assert "(2 finished before)" in capsys.readouterr().out

    # A finished run's folder missing a file is no finished run: it was kept as ok.
    (out / "small-1" / "metrics.json").unlink()
    assert sweep(path, out, "--workers", "2", "--resume") == 0
    assert "(3 finished before)" in capsys.readouterr().out
    assert (out / "small-1" / "metrics.json").is_file()


def test_a_run_whose_health_names_a_problem_is_unhealthy_not_ok(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A gain so high the controller asks for more field than the coils make: every tick
    saturates. The run finished, so the sweep does not fail, but nothing calls it ok."""
    text = """
scenario = "closed_line_rig_6Hz.toml"
[grid]
control.kp_Nm_per_rad_s = [1.0]
duration_s = [4]
control.settle_s = [1]
sensors.vision = ["ideal"]
sensors.calibrate_fbg = [false]
outputs.plots = [false]
"""
    path, out = write_sweep(tmp_path, text, "gain"), tmp_path / "out"
    assert sweep(path, out) == 0
    captured = capsys.readouterr()
    assert "gain: 0 of 1 runs ok, 1 unhealthy" in captured.out
    assert "warning: gain-0: saturated on" in captured.err
    [row] = table(out)
    assert row["status"] == "unhealthy" and str(row["reason"]).startswith("saturated on")
    assert "## Runs whose health names a problem" in (out / "summary.md").read_text()
    assert sweep(path, out, "--resume") == 0  # it finished: resume keeps it
    assert "(1 finished before)" in capsys.readouterr().out


def test_a_run_that_misses_its_target_is_missed_not_ok(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A navigation run too short to reach target A: `twin run` exits 1 on it, while the
    sweep called it ok and its summary showed no navigation figure."""
    text = 'scenario = "heart_targets.toml"\n[grid]\nduration_s = [2]\ntip_camera.video = [false]\n'
    path, out = write_sweep(tmp_path, text, "nav"), tmp_path / "out"
    assert sweep(path, out) == 0
    captured = capsys.readouterr()
    assert "nav: 0 of 1 runs ok, 1 missed a tolerance or target" in captured.out
    assert "missed nav-0: target A missed" in captured.err
    [row] = table(out)
    assert row["status"] == "missed" and str(row["reason"]).startswith("target A missed")
    targets = json.loads(str(row["navigation.targets"]))  # records as JSON, not a repr
    assert [t["name"] for t in targets] == ["A", "B", "C"] and not targets[0]["reached"]
    assert "## Runs that missed a tolerance or a target" in (out / "summary.md").read_text()


def test_resume_runs_again_what_ran_on_a_base_scenario_since_changed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = (SCENARIOS / "vertical_square_10mT.toml").read_text()
    (tmp_path / "base.toml").write_text(base)
    text = 'scenario = "base.toml"\n[grid]\nduration_s = [2.5]\n"control.settle_s" = [1]\n'
    path, out = write_sweep(tmp_path, text, "edited"), tmp_path / "out"
    assert sweep(path, out) == 0
    [before] = table(out)
    (tmp_path / "base.toml").write_text(base.replace("B_max_mT = 10", "B_max_mT = 15"))
    capsys.readouterr()
    assert sweep(path, out, "--resume") == 0
    assert "finished before" not in capsys.readouterr().out
    [after] = table(out)
    assert after["scenario_fingerprint"] != before["scenario_fingerprint"]
    assert after["tip_error_mm.y.mean"] != before["tip_error_mm.y.mean"]


def test_a_sweep_grown_past_ten_runs_keeps_the_names_resume_finds(tmp_path: Path) -> None:
    # The first key varies slowest: values appended to it append runs. Zero-padded names
    # (x-3 → x-03 past ten runs) made --resume find none of the runs already done.
    grid = 'scenario = "vertical_square_10mT.toml"\n[grid]\nduration_s = {}\n'
    grid += '"control.settle_s" = [0.5, 1]\n'
    few = load_plan(write_sweep(tmp_path, grid.format("[2, 3]"), "grown"))
    many = load_plan(write_sweep(tmp_path, grid.format("[2, 3, 4, 5, 6, 7]"), "grown"))
    assert len(many.runs) == 12
    for run, again in zip(few.runs, many.runs, strict=False):
        assert run.name == again.name
        assert fingerprint(run.scenario) == fingerprint(again.scenario)


class _Interrupted:
    """A backend whose runs finish at once, `finished` of them, before a Ctrl-C."""

    def __init__(self, finished: int) -> None:
        self.finished = finished

    def __enter__(self) -> _Interrupted:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def run(self, tasks: list[Task], record: Callable[[dict], None]) -> None:
        for task in tasks[: self.finished]:
            record({"run": task.run.name, "status": "failed", "reason": "quick", "wall_s": 0.0})
        raise KeyboardInterrupt


def test_the_table_is_rewritten_as_runs_finish_not_after_each_and_kept_on_ctrl_c(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Rewritten after every run, a 10 000-run sweep spent ~1.5 h on its table.
    text = 'scenario = "vertical_square_10mT.toml"\n[grid]\nduration_s = [4, 5, 6, 7, 8, 9]\n'
    plan, out = load_plan(write_sweep(tmp_path, text, "quick")), tmp_path / "out"
    writes = []
    monkeypatch.setattr(sweep_run, "write_tables", lambda *a: writes.append(len(a[2])))
    with pytest.raises(KeyboardInterrupt):
        sweep_run.run_plan(plan, out, _Interrupted(5), progress=False)
    assert writes == [1, 5]  # the first at once, then the rest when Ctrl-C ended the runs


def test_ctrl_c_tells_how_to_go_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    text = 'scenario = "vertical_square_10mT.toml"\n[grid]\nduration_s = [4, 5]\n'
    path, out = write_sweep(tmp_path, text, "quick"), tmp_path / "out"
    real = sweep_run.run_plan
    monkeypatch.setattr(
        sweep_run, "run_plan", lambda plan, o, *a: real(plan, o, _Interrupted(1), progress=False)
    )
    assert run_cli(["sweep", str(path), "--out", str(out)]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-2:] == [f"stopped: rerun with --resume --out {out} to run what is left", "aborted"]


def test_one_number_written_two_ways_is_not_a_varied_key(tmp_path: Path) -> None:
    text = 'scenario = "vertical_square_10mT.toml"\n[grid]\nduration_s = [5, 5.0]\n'
    plan = load_plan(write_sweep(tmp_path, text, "same"))
    assert len(plan.runs) == 2 and plan.varying() == []


def test_the_shipped_example_sweep_is_valid() -> None:
    plan = load_plan(SCENARIOS / "sweeps" / "stiffness_ki.toml")
    assert len(plan.runs) == 8 and len({run.name for run in plan.runs}) == 8
    assert plan.varying() == [
        "mismatch.stiffness_scale",
        "control.ki_Nm_per_rad_s2",
        "sensors.fbg_noise_pm",
    ]
