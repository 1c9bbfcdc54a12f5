"""Render docs/long_tube.png for the README: the generated long tube (spherical fidelity),
hanging vertically in PaCMag, bent onto its stops by a 15 mT field at 60° to its axis."""

from __future__ import annotations

import math

import imageio.v3 as iio
import mujoco
import numpy as np

from twin.design import load_design
from twin.field import currents_for_field, load_calibration, load_coils
from twin.model.chain import build_chain
from twin.model.mjcf import build_spec
from twin.paths import REPO
from twin.plant import Plant

OUT = REPO / "docs" / "long_tube.png"

if __name__ == "__main__":
    field = load_calibration()
    chain = build_chain(load_design("long"))
    limits = load_coils().current_limits
    plant = Plant(build_spec(chain, "long").compile(), chain, field, limits)
    angle = math.radians(60)
    wanted = 15e-3 * np.array([math.sin(angle), 0.0, -math.cos(angle)])
    tip = plant.state().magnet_positions[0]
    plant.set_currents(currents_for_field(field, wanted, tip, limits).currents)
    for _ in range(round(4.0 / plant.timestep)):
        plant.step()
    model = plant.model
    model.vis.global_.offwidth, model.vis.global_.offheight = 800, 600
    model.vis.headlight.ambient[:] = 0.35
    model.vis.headlight.diffuse[:] = 0.7
    with mujoco.Renderer(model, 600, 800) as renderer:
        camera = mujoco.MjvCamera()
        camera.lookat[:] = [0.012, 0.0, 0.035]
        camera.distance, camera.azimuth, camera.elevation = 0.14, 95.0, -12.0
        renderer.update_scene(plant.data, camera)
        iio.imwrite(OUT, renderer.render())
    print(f"wrote {OUT}")
