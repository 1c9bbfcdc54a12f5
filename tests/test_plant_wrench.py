"""The plant's compiled per-step wrench writes what `magnet_wrench` gives into MuJoCo's
xfrc_applied, for the magnet bodies only."""

from __future__ import annotations

import numpy as np

from twin.field import magnet_wrench
from twin.field.wrench import apply_kernel


def test_compiled_wrench_is_magnet_wrench_in_place() -> None:
    rng = np.random.default_rng(7)
    nbody, first, n, moment = 9, 5, 3, 0.04
    xmat = rng.normal(size=(nbody, 9))
    B = rng.normal(size=(n, 3)) * 1e-2
    dBdp = rng.normal(size=(n, 3, 3)) * 0.3
    xfrc = np.full((nbody, 6), 7.0)
    apply_kernel()(first, moment, xmat, B, dBdp, xfrc)
    forces, torques = magnet_wrench(B, dBdp, moment * xmat[first : first + n, 0::3])
    np.testing.assert_allclose(xfrc[first : first + n, :3], forces, rtol=1e-15, atol=1e-18)
    np.testing.assert_allclose(xfrc[first : first + n, 3:], torques, rtol=1e-15, atol=1e-18)
    assert (np.delete(xfrc, np.s_[first : first + n], axis=0) == 7.0).all()
