"""Solid-harmonic basis of the magnetic scalar potential, written on Cartesian monomials.

In the source-free workspace B = -∇φ with ∇²φ = 0, so φ is a sum of harmonic homogeneous
polynomials (regular solid harmonics) of degree 1..L, and B is linear in their coefficients
(the Cartesian multipole expansion behind paper Eq. 11, ref. [26]). The basis used here is
the canonical one fixed by its data on the plane x = 0: for each monomial y^b z^c of degree l
the harmonic polynomial equal to it there with zero x-derivative, and for each of degree l - 1
the one that vanishes there with x-derivative y^b z^c — 2l + 1 per degree, with exact
rational coefficients, so a fit is reproducible to the last bit across machines.

Polynomials are dense arrays P[a, b, c], the coefficient of x^a y^b z^c.
"""

from __future__ import annotations

import numpy as np


def exponents(max_degree: int) -> np.ndarray:
    """(K, 3) exponents (a, b, c) of every monomial of total degree <= max_degree."""
    return np.array(
        [
            (a, b, n - a - b)
            for n in range(max_degree + 1)
            for a in range(n, -1, -1)
            for b in range(n - a, -1, -1)
        ],
        dtype=int,
    ).reshape(-1, 3)


def derivative(poly: np.ndarray, axis: int) -> np.ndarray:
    """∂P/∂p_axis of a dense polynomial, in the same array shape."""
    moved = np.moveaxis(poly, axis, 0)
    out = np.zeros_like(moved)
    powers = np.arange(1, moved.shape[0]).reshape(-1, *([1] * (poly.ndim - 1)))
    out[:-1] = moved[1:] * powers
    return np.moveaxis(out, 0, axis)


def laplacian(poly: np.ndarray) -> np.ndarray:
    out = np.zeros_like(poly)
    for axis in range(poly.ndim):
        out += derivative(derivative(poly, axis), axis)
    return out


def harmonic_polynomials(degree: int) -> list[np.ndarray]:
    """The basis of harmonic polynomials of degree 1..degree, each a dense (L+1)³ array."""
    size = degree + 1
    basis = []
    for n in range(1, degree + 1):
        seeds = [(0, b, n - b) for b in range(n, -1, -1)]
        seeds += [(1, b, n - 1 - b) for b in range(n - 1, -1, -1)]
        for seed in seeds:
            poly = np.zeros((size, size, size))
            poly[seed] = 1.0
            # φ = Σ x^k f_k(y, z) is harmonic iff f_{k+2} = -∇²_yz f_k / ((k+1)(k+2)).
            for k in range(seed[0], size - 2):
                poly[k + 2] = -laplacian(poly[k]) / ((k + 1) * (k + 2))
            basis.append(poly)
    return basis


def field_basis(degree: int) -> np.ndarray:
    """(K, 3, n) coefficients, on the monomials of `exponents(degree - 1)`, of -∇ of each
    basis potential: column k is the field of unit coefficient k."""
    exps = exponents(degree - 1)
    index = (exps[:, 0], exps[:, 1], exps[:, 2])
    potentials = harmonic_polynomials(degree)
    out = np.empty((len(exps), 3, len(potentials)))
    for k, phi in enumerate(potentials):
        for i in range(3):
            out[:, i, k] = -derivative(phi, i)[index]
    return out


def derivative_matrix(max_degree: int, axis: int) -> np.ndarray:
    """(K, K) matrix D with D @ c the coefficients of ∂/∂p_axis of the polynomial c, both
    on the monomials of `exponents(max_degree)`."""
    exps = exponents(max_degree)
    row = {tuple(e): k for k, e in enumerate(exps)}
    d = np.zeros((len(exps), len(exps)))
    for k, e in enumerate(exps):
        if e[axis] > 0:
            lower = e.copy()
            lower[axis] -= 1
            d[row[tuple(lower)], k] = e[axis]
    return d


def basis_size(degree: int) -> int:
    """Number of basis potentials of degree 1..degree."""
    return (degree + 1) ** 2 - 1


def monomials(q: np.ndarray, max_degree: int) -> np.ndarray:
    """(n, K) values at the (n, 3) points q of the monomials of `exponents(max_degree)`."""
    return np.prod(np.asarray(q, dtype=float)[:, None, :] ** exponents(max_degree), axis=2)
