"""The tube's colliders: one capsule for every `COLLIDER_LINKS` links, along the first one's
axis, stands for the tube within 0.05 mm even with every flexure on its stop; the drawn link
capsules collide with nothing."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twin.design import load_design
from twin.model import names
from twin.model.chain import build_chain
from twin.model.mjcf import COLLIDER_GROUP, COLLIDER_LINKS, ModelOptions, build_spec

TOLERANCE = 0.05e-3  # m: L·θ_max ≈ 0.04 mm for the shipped designs' 1.67 mm links


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each point (n, 3) to the segment a-b."""
    d = b - a
    t = np.clip((points - a) @ d / (d @ d), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * d), axis=1)


@pytest.mark.parametrize("signs", ["same", "alternating", "random"])
def test_colliders_follow_the_tube_with_every_flexure_on_its_stop(signs: str) -> None:
    chain = build_chain(load_design("combined"), magnet_count=2)
    model = build_spec(chain, "colliders", ModelOptions("spherical")).compile()
    data = mujoco.MjData(model)
    limited = np.flatnonzero(model.jnt_limited)
    assert len(limited) == len(chain.flexures)  # one primary hinge with a stop per flexure
    sign = {
        "same": np.ones(len(limited)),
        "alternating": (-1.0) ** np.arange(len(limited)),
        "random": np.random.default_rng(7).choice([-1.0, 1.0], len(limited)),
    }[signs]
    data.qpos[model.jnt_qposadr[limited]] = sign * model.jnt_range[limited, 1]
    mujoco.mj_kinematics(model, data)

    worst = 0.0
    for j, link in enumerate(chain.links):
        body = model.body(names.link(j)).id
        along = np.linspace(0.0, 2 * link.com, 9)
        points = data.xpos[body] + along[:, None] * data.xmat[body].reshape(3, 3)[:, 0]
        collider = model.geom(names.collider(j - j % COLLIDER_LINKS))
        axis = data.geom_xmat[collider.id].reshape(3, 3)[:, 2] * collider.size[1]
        centre = data.geom_xpos[collider.id]
        assert collider.size[0] == pytest.approx(chain.radius)
        worst = max(worst, float(_segment_distance(points, centre - axis, centre + axis).max()))
    assert worst <= TOLERANCE, f"a collider strays {worst * 1e3:.3f} mm from the tube"
    if signs == "same":  # bent all one way, the colliders do stray, by about L·θ_max
        assert worst > 0.5 * TOLERANCE


def test_only_the_colliders_and_magnets_collide() -> None:
    chain = build_chain(load_design("combined"), magnet_count=2)
    model = build_spec(chain, "colliders", ModelOptions("planar")).compile()
    colliding = {
        model.geom(g).name
        for g in range(model.ngeom)
        if model.geom_contype[g] or model.geom_conaffinity[g]
    }
    colliders = {names.collider(j) for j in range(0, len(chain.links), COLLIDER_LINKS)}
    magnets = {names.magnet(k) for k in range(chain.magnet_count)}
    assert colliding == colliders | magnets
    assert all(model.geom(name).group[0] == COLLIDER_GROUP for name in colliders)
    # together the colliders span the tube from its base to the last link's end
    spans = sum(2 * model.geom(name).size[1] for name in colliders)
    assert spans == pytest.approx(sum(2 * link.com for link in chain.links))
