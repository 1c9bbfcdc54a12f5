"""The magnetic wrench on the tip magnets, each a point dipole at its own position.

τ = μ × B and F = (μ·∇)B (paper Sec. III-B; in the curl-free coil field (μ·∇)B = ∇(μ·B)).
Each physics step the plant evaluates the field model once for all magnets as one batch,
then calls `magnet_wrench` and applies the result to each magnet's own body.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np

from twin.errors import TwinError


def check_moments(moments: np.ndarray) -> np.ndarray:
    """(n, 3) world-frame dipole moments in A·m², rejected once at set-up if any is zero or
    not finite (a magnet without a moment is a modelling mistake, not a physics result)."""
    m = np.asarray(moments, dtype=float)
    if m.ndim != 2 or m.shape[1] != 3 or len(m) == 0:
        raise TwinError(f"magnet moments must be an (n, 3) array in A·m², got shape {m.shape}")
    norms = np.linalg.norm(m, axis=1)
    bad = ~(np.isfinite(norms) & (norms > 0))
    if bad.any():
        k = int(np.argmax(bad))
        raise TwinError(
            f"magnet {k} has moment {m[k].tolist()} A·m² — every tip magnet needs a finite, "
            "nonzero dipole moment (check magnets.dipole_moment_Am2)"
        )
    return m


def magnet_wrench(
    B: np.ndarray, dBdp: np.ndarray, moments: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Forces (n, 3) N at each magnet's centre and torques (n, 3) N·m on it, from the field
    B (n, 3) T and its gradient dBdp (n, 3, 3) T/m (dBdp[k, i, j] = ∂B_i/∂p_j) there."""
    forces = (dBdp @ moments[:, :, None])[:, :, 0]  # F_i = Σ_j μ_j ∂B_i/∂p_j
    return forces, cross(moments, B)


_NEXT = np.array([1, 2, 0])
_PREV = np.array([2, 0, 1])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b along the last axis (rows or one vector), as np.cross computes it; np.cross
    costs several times more on a few rows (~17 µs on one vector)."""
    return a.take(_NEXT, axis=-1) * b.take(_PREV, axis=-1) - a.take(_PREV, axis=-1) * b.take(
        _NEXT, axis=-1
    )


def _apply_kernel(
    first: int,
    moment: float,
    xmat: np.ndarray,
    B: np.ndarray,
    dBdp: np.ndarray,
    xfrc_applied: np.ndarray,
) -> None:
    """`magnet_wrench` for the magnet bodies first, first + 1, …, written into MuJoCo's
    (nbody, 6) xfrc_applied in place: μ_k = moment·(body x axis, column 0 of xmat), then
    F = (∂B/∂p)·μ and τ = μ × B, summed in the same order as `magnet_wrench`."""
    for k in range(B.shape[0]):
        body = first + k
        m0 = moment * xmat[body, 0]
        m1 = moment * xmat[body, 3]
        m2 = moment * xmat[body, 6]
        out = xfrc_applied[body]
        for i in range(3):
            out[i] = dBdp[k, i, 0] * m0 + dBdp[k, i, 1] * m1 + dBdp[k, i, 2] * m2
        out[3] = m1 * B[k, 2] - m2 * B[k, 1]
        out[4] = m2 * B[k, 0] - m0 * B[k, 2]
        out[5] = m0 * B[k, 1] - m1 * B[k, 0]


@functools.cache
def apply_kernel() -> Callable[[int, float, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]:
    """The plant's per-step wrench, compiled on first use (as `twin.field.fitted._kernels`):
    `apply_kernel()(first, moment, data.xmat, B, dBdp, data.xfrc_applied)`."""
    import numba

    return numba.njit(cache=True)(_apply_kernel)
