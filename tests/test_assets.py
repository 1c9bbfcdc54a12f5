"""Every committed MJCF scene compiles, steps cleanly, and matches its generator."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twin.model import names
from twin.model.assets import generated_files
from twin.paths import MJCF

SCENES = sorted(MJCF.glob("*/scene.xml"))


def test_committed_mjcf_is_current() -> None:
    fresh = generated_files()
    committed = {p.relative_to(MJCF) for p in MJCF.rglob("*.xml")}
    assert committed == set(fresh), "run: python tools/generate_assets.py"
    stale = [str(p) for p, text in fresh.items() if (MJCF / p).read_text() != text]
    assert not stale, f"stale: {stale} — run: python tools/generate_assets.py"


@pytest.mark.parametrize("scene", SCENES, ids=[s.parent.name for s in SCENES])
def test_scene_steps_one_second_under_random_tip_wrenches(scene, mujoco_warnings) -> None:
    model = mujoco.MjModel.from_xml_path(str(scene))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    magnets = [b for b in range(model.nbody) if model.body(b).name.startswith(names.magnet(0)[:-1])]
    for step in range(round(1.0 / model.opt.timestep)):
        if step % 20 == 0:  # a new wrench every 0.1 s, up to 2 mN and 1.5 mN·m per magnet
            scale = np.array([2e-3] * 3 + [1.5e-3] * 3)
            wrench = rng.uniform(-1, 1, (len(magnets), 6)) * scale
        data.xfrc_applied[magnets] = wrench
        mujoco.mj_step(model, data)
    assert np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()
    assert not mujoco_warnings
    assert all(w.number == 0 for w in data.warning)
    assert len(magnets) == 2 and model.ncam == 1 and model.site(names.TIP).id >= 0
