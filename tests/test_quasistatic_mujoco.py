"""The quasi-static model against the MuJoCo plant built from the same chain.

Same loads on both: gravity (in the MuJoCo model), and on each magnet the torque μ × B and
the force ∇(μ·B), recomputed every step from the magnet's current pose and applied through
`xfrc_applied`. MuJoCo steps from the straight tube until the tube is at rest; the model
solves cold from the straight tube. Agreement is asked for in the paper's measures: Δd (the
mean over the N segment end points of the position error) ≤ 0.05 mm, tip ≤ 0.1 mm.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twin.design import load_design
from twin.field import load_calibration
from twin.model import names
from twin.model.chain import FIDELITIES, build_chain
from twin.model.mjcf import ModelOptions, build_spec
from twin.quasistatic import Field, QuasiStaticModel, linear_field, uniform_field

CHAIN = build_chain(load_design("long"), magnet_count=3)
CASES = 26  # per configuration: 52 per fidelity
MIN_STEPS, MAX_STEPS, CHUNK = 400, 1600, 100  # 5 ms steps: 2 s to 8 s simulated
AT_REST = 1e-5  # rad/s, largest joint speed accepted as settled
SHAPE_TOLERANCE = 0.05e-3  # m, Δd
TIP_TOLERANCE = 0.1e-3  # m


def _fields(rotation: np.ndarray, seed: int) -> list[Field]:
    """5–40 mT at 0–100° from the tube axis, all around it; every third with a gradient."""
    rng = np.random.default_rng(seed)
    fields = []
    for i in range(CASES):
        magnitude = rng.uniform(5e-3, 40e-3)
        elevation, azimuth = np.radians(rng.uniform(0, 100)), rng.uniform(0, 2 * np.pi)
        direction = np.array(
            [
                np.cos(elevation),
                np.sin(elevation) * np.sin(azimuth),
                np.sin(elevation) * np.cos(azimuth),
            ]
        )
        B = magnitude * rotation @ direction
        if i % 3 == 2:  # symmetric traceless, up to 0.2 T/m: forces of a few magnet weights
            A = rng.normal(size=(3, 3))
            G = A + A.T - 2 * np.trace(A) / 3 * np.eye(3)
            fields.append(linear_field(B, 0.2 * G / np.abs(G).max()))
        else:
            fields.append(uniform_field(B))
    return fields


class _Plant:
    """The compiled MuJoCo model and the wrench loop on its magnets."""

    def __init__(self, fidelity: str, configuration: str) -> None:
        options = ModelOptions(fidelity=fidelity, configuration=configuration)
        self.model = build_spec(CHAIN, "long", options).compile()
        self.data = mujoco.MjData(self.model)
        self.magnets = [self.model.body(names.magnet(k)).id for k in range(CHAIN.magnet_count)]
        ends = [2 * i + 2 for i in range(len(CHAIN.flexures) // 2)]  # link of segment i's end
        self.ends = [self.model.body(names.link(j)).id for j in ends]
        self.tip = self.model.site(names.TIP).id

    def settle(self, field: Field) -> tuple[np.ndarray, np.ndarray, float]:
        """Segment end points, tip and the last max |qvel| after stepping to rest."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        mujoco.mj_forward(m, d)
        steps, speed = 0, np.inf
        while steps < MAX_STEPS and (steps < MIN_STEPS or speed > AT_REST):
            for _ in range(CHUNK):
                mu = CHAIN.dipole_moment * d.xmat[self.magnets].reshape(-1, 3, 3)[:, :, 0]
                B, dBdp = field(d.xpos[self.magnets])
                d.xfrc_applied[self.magnets, :3] = np.einsum("kij,ki->kj", dBdp, mu)
                d.xfrc_applied[self.magnets, 3:] = np.cross(mu, B)
                mujoco.mj_step(m, d)
            steps += CHUNK
            speed = float(np.abs(d.qvel).max())
        mujoco.mj_kinematics(m, d)
        x_axes = d.xmat[self.ends].reshape(-1, 3, 3)[:, :, 0]
        segments = d.xpos[self.ends] + 0.5 * CHAIN.pitch * x_axes
        return segments, d.site_xpos[self.tip].copy(), speed


def _compare(plant: _Plant, model: QuasiStaticModel, field: Field) -> tuple[float, float, int]:
    """Δd and tip error (m) between the settled plant and a cold solve, and stops hit."""
    model.reset()
    result = model.solve(field)
    assert result.converged
    segments, tip, speed = plant.settle(field)
    assert speed <= AT_REST, f"MuJoCo not at rest after {MAX_STEPS} steps"
    shape = float(np.linalg.norm(segments - result.segment_positions, axis=1).mean())
    return (
        shape,
        float(np.linalg.norm(tip - result.tip_position)),
        int(np.abs(result.on_stop).sum()),
    )


@pytest.mark.parametrize("fidelity", FIDELITIES)
def test_model_agrees_with_mujoco_over_a_field_grid(fidelity) -> None:
    errors = []
    for seed, configuration in enumerate(("vertical", "horizontal")):
        plant = _Plant(fidelity, configuration)
        model = QuasiStaticModel(CHAIN, fidelity, configuration)
        errors += [_compare(plant, model, f) for f in _fields(model.kin.base_rotation, seed)]
    shape, tip, stops = (np.array(e) for e in zip(*errors, strict=True))
    print(f"{fidelity}: worst Δd {shape.max() * 1e3:.4f} mm, worst tip {tip.max() * 1e3:.4f} mm")
    assert shape.max() <= SHAPE_TOLERANCE and tip.max() <= TIP_TOLERANCE
    # The grid covers free tubes and tubes pinned on most of their stops.
    assert stops.min() == 0 and stops.max() >= 35


def test_model_agrees_with_mujoco_in_the_fitted_coil_field() -> None:
    """The PaCMag field model: gradients that vary over the magnets (the solver's Hessian
    leaves out ∂²B/∂p², so this checks it still converges to the plant's equilibrium)."""
    coil_field = load_calibration()
    rng = np.random.default_rng(7)
    for configuration in ("vertical", "horizontal"):
        plant = _Plant("spherical", configuration)
        model = QuasiStaticModel(CHAIN, "spherical", configuration)
        for _ in range(3):
            currents = rng.uniform(-1, 1, 3)
            unit = np.linalg.norm(coil_field.field_and_gradient(np.zeros((1, 3)), currents)[0])
            currents *= rng.uniform(5e-3, 40e-3) / unit  # 5–40 mT at the workspace centre

            def field(points: np.ndarray, currents=currents) -> tuple[np.ndarray, np.ndarray]:
                return coil_field.field_and_gradient(points, currents)

            shape, tip, _ = _compare(plant, model, field)
            assert shape <= SHAPE_TOLERANCE and tip <= TIP_TOLERANCE


def test_a_tilted_rig_plant_starts_at_its_own_rest() -> None:
    """A rig scenario's plant is mounted tilted (`mismatch.base_tilt_deg`): its rest shape is
    the model's on that tilted mount, so the settle before time 0 turns no coordinate by
    more than 4e-5 rad (measured 1.4e-5, the model's and MuJoCo's own difference; on the
    untilted mount's rest shape, 1.0e-4)."""
    from twin.paths import SCENARIOS
    from twin.scenario.parts import build_parts
    from twin.scenario.schema import load_scenario

    scenario = load_scenario(SCENARIOS / "closed_line_rig_100Hz.toml")
    assert scenario.mismatch.base_tilt_deg != 0
    plant = build_parts(scenario).plant  # reset: the rest shape, then the settle
    settled = plant.data.qpos[plant._tube_qpos]
    assert np.abs(settled - plant._rest_shape).max() < 4e-5
