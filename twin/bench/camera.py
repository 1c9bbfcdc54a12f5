"""`twin bench camera`: what the tip camera costs.

The scene is the navigation one: the combined tube on the stage (`rig = "feasibility"`,
planar), the artery in its horizontal placement, the stage retracted to -45 mm, a 36 mT field
lifting the tip onto the entry's axis, then the insertion to -10 mm. Each `tip` row renders
that scene's tip camera at one size:

- `render_ms`: one `TipCamera.measure` (MuJoCo's scene update and its render read back), at
  the state reached mid-insertion (the lumen in view), best of several;
- `encode_ms`: the JPEG the viewer's panel sends of it (viser's encoder without OpenCV:
  imageio's Pillow, quality 75);
- `sim_rtf_without` / `sim_rtf_with`: the headless run's real-time factor without the camera
  and with it at 30 Hz (28.6 Hz, the nearest whole number of 5 ms steps), best of alternating
  rounds; `cost` = 1 - with / without, the share of the sim's speed the camera takes.

The camera renders inside the loop's tick, so each simulated second pays ~28.6 renders
whatever the sim's own speed: with physics at ~30× real time (33 ms per simulated second),
a 10-13 ms render is ~10× the physics, and the 15 % goal needs ≤ 0.2 ms a frame (a GPU's
EGL) or a sim no faster than ~1.1× real time. `render_cpu_at_1x` is the share of one CPU the
camera takes when the sim is paced to real time (the viewer at 1×).

The `tip (viewer panel, …)` rows count the images the viewer's panel shows per wall second
(server side: the image handle replaced), flat out and at the viewer's default 1×, beside
the frames the camera made and the sim's real-time factor (goal ≥ 25 images/s).

The `stereo` row times one frame of `twin/sensors/stereo.py`'s rendered stereo pair (two
segmentation renders at the size its `width` and `height` say, segmentation, fits and
triangulation) on the rig it is for, the
long tube hanging straight; its `rate_hz` is the most it can run at (goal ≥ 30 Hz). Without
that module the row's figures are null.
"""

from __future__ import annotations

import importlib.util
import time
from types import SimpleNamespace
from typing import Any, cast

import imageio.v3 as iio
import mujoco
import numpy as np

from twin.bench.timing import emit, us_per_call
from twin.design import load_design
from twin.loop import SimLoop
from twin.model.chain import build_chain
from twin.model.mjcf import ModelOptions, build_spec
from twin.plant import PlantState
from twin.scenario.build import build_loop
from twin.scenario.schema import Scenario
from twin.sensors.camera import TIP_CAMERA, TipCamera

SIZES = ((200, 200), (400, 400))
RATE_HZ = 30.0
DURATION_S = 4.0  # the README's schedule: held retracted to 1.5 s, then in to -10 mm at 4 s
MEASURE_AT_S = 3.0  # mid-insertion: the lumen fills the view
ROUNDS = 3  # alternating, best of: noise on a shared machine only adds time
JPEG_QUALITY = 75  # viser's default
VIEWER_DURATION_S = 120.0  # s simulated: the viewer row's count ends long before


def navigation(camera: tuple[int, int] | None, duration_s: float = DURATION_S) -> Scenario:
    """The navigation scene as a scenario, with the tip camera at `camera` = (w, h) px; a
    longer `duration_s` holds the stage where the insertion ends."""
    data: dict[str, Any] = {
        "rig": "feasibility",
        "name": "bench_camera",
        "fidelity": "planar",
        "duration_s": duration_s,
        "control": {"kind": "field", "points": [[0, 0, 0, 36], [duration_s, 0, 0, 36]]},
        "stage": {
            "start_mm": -45,
            "max_speed_mm_per_s": 10,
            "schedule": [[0, -45], [1.5, -45], [DURATION_S, -10]],
        },
        "phantom": [{"name": "artery", "placement": "horizontal"}],
    }
    if camera is not None:
        data["tip_camera"] = {
            "width": camera[0],
            "height": camera[1],
            "rate_hz": RATE_HZ,
            "video": False,
        }
    return Scenario.model_validate(data)


def real_time_factor(scenario: Scenario) -> float:
    loop = build_loop(scenario)
    # Every frame rendered, as a run writing its video has them: unwatched, the loop skips
    # the frames no control tick reads (a third of them at 20 Hz control).
    loop.watch(TIP_CAMERA, lambda frame: None)
    start = time.perf_counter()
    loop.run(scenario.duration_s)
    return loop.time / (time.perf_counter() - start)


def camera_of(loop: SimLoop) -> TipCamera:
    return next(s for s in loop.sensors if isinstance(s, TipCamera))


def tip_row(size: tuple[int, int], without: float) -> dict[str, Any]:
    scenario = navigation(size)
    loop = build_loop(scenario)
    loop.run(MEASURE_AT_S)
    camera = camera_of(loop)
    truth = loop.plant.state()
    render = us_per_call(lambda: camera.measure(truth), min_seconds=0.5) / 1e3
    image = camera.measure(truth).image
    encode = (
        us_per_call(lambda: iio.imwrite("<bytes>", image, extension=".jpeg", quality=JPEG_QUALITY))
        / 1e3
    )
    rate = loop.rates["tip_camera"]
    with_camera = max(real_time_factor(scenario) for _ in range(ROUNDS))
    camera.close()
    return {
        "camera": "tip",
        "width": size[0],
        "height": size[1],
        "rate_hz": rate,
        "render_ms": render,
        "encode_ms": encode,
        "sim_rtf_without": without,
        "sim_rtf_with": with_camera,
        "cost": 1.0 - with_camera / without,
        "render_cpu_at_1x": render * rate / 1e3,
        "mean_pixel": float(np.mean(image)),  # 0: the camera saw nothing (a bad state)
    }


def stereo_row() -> dict[str, Any]:
    """The rendered stereo pair's figures (two segmentation renders, the fits and the
    triangulation per frame) on the rig it is for: the long tube hanging straight, planar.
    Null while `twin/sensors/stereo.py` is not there."""
    row: dict[str, Any] = {
        "camera": "stereo",
        "width": None,
        "height": None,
        "rate_hz": None,
        "render_ms": None,
        "encode_ms": None,
        "sim_rtf_without": None,
        "sim_rtf_with": None,
        "cost": None,
        "render_cpu_at_1x": None,
        "mean_pixel": None,
    }
    if importlib.util.find_spec("twin.sensors.stereo") is None:
        return row
    module = importlib.import_module("twin.sensors.stereo")
    chain = build_chain(load_design("long"))
    sensor = module.RenderedStereo(chain, "vertical")
    spec = build_spec(chain, "long", ModelOptions("planar", "vertical"))
    sensor.edit_spec(spec)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    sensor.initialize(model, data)
    truth = cast(PlantState, SimpleNamespace(time=0.0))  # the pipeline reads only its time
    if sensor.measure(truth) is None:
        return row  # the views did not see the tube: nothing to time
    measure = us_per_call(lambda: sensor.measure(truth), min_seconds=0.5) / 1e3
    sensor.close()
    row.update(
        width=sensor.config.width,
        height=sensor.config.height,
        rate_hz=1e3 / measure,  # the most it runs at: its goal is ≥ 30 Hz
        render_ms=measure,
    )
    return row


def viewer_row(speed: float | None, seconds: float = 4.0) -> dict[str, Any]:
    """The live image in the viewer's panel, the sim at `speed` × real time (None: flat
    out; 1 is the viewer's default): images shown per wall second, beside the frames the
    camera made in that time (the panel cannot show more) and the sim's real-time factor.
    The scenario lasts VIEWER_DURATION_S, so that it is still running when the count ends
    (at 4 s it ended inside the window, and the idle rest of the window read as 6-8
    images/s)."""
    import socket

    from twin.viewer.app import Viewer
    from twin.viewer.session import from_scenario

    with socket.socket() as probe:  # a free port on this machine's loopback
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    session = from_scenario(navigation(SIZES[0], VIEWER_DURATION_S))
    viewer = Viewer(session, port=port, speed=speed)
    try:
        time.sleep(1.0)  # past the first frames
        shown, sim, wall = len(viewer.image_updates), viewer.snapshot.time, time.perf_counter()
        time.sleep(seconds)
        elapsed = time.perf_counter() - wall
        images = (len(viewer.image_updates) - shown) / elapsed
        made = (viewer.snapshot.time - sim) * viewer.session.loop.rates["tip_camera"] / elapsed
        rtf = (viewer.snapshot.time - sim) / elapsed
        if not viewer.snapshot.running:
            raise RuntimeError("the viewer's scenario ended inside the count: lengthen it")
    finally:
        viewer.close()
    return {
        "camera": "tip (viewer panel, flat out)"
        if speed is None
        else f"tip (viewer panel, {speed:g}x)",
        "width": SIZES[0][0],
        "height": SIZES[0][1],
        "viewer_images_per_s": images,
        "frames_made_per_s": made,
        "sim_rtf_with": rtf,
    }


def run(as_json: bool) -> None:
    without = max(real_time_factor(navigation(None)) for _ in range(ROUNDS))
    rows = [tip_row(size, without) for size in SIZES]
    rows += [viewer_row(speed) for speed in (None, 1.0)]
    rows.append(stereo_row())
    emit(
        f"tip camera cost (navigation scene, {DURATION_S:g} s simulated flat out, best of "
        f"{ROUNDS}; stereo: null without twin/sensors/stereo.py)",
        rows,
        as_json,
    )
