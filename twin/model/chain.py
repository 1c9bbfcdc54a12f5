"""The notched tube as a chain of rigid links and spherical flexure joints (paper III-A, Fig. 3).

This is the one description both the MuJoCo generator and the quasi-static model are built
from, so the plant and the model cannot disagree about geometry, stiffness or mass.

Frame: the tube's own x axis runs from base to tip. Each of the N segments holds two flexure
pairs (joints 2 and 3 of the paper); the 2N joints sit at the middle of equal pitches
p = L/(2N), so a segment's links are l1 = p/2, l2 = p, l3 = p/2 (Fig. 3). A joint rotates
β about y, then γ about z, then α about x (Eq. 15: R = Ry(β)·Rz(γ)·Rx(α)). Joint 2 of a
segment bends primarily about y, joint 3 about z (I_2^y = I_3^z = w³t/12).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from twin.design.mechanics import mechanics, tube_volume
from twin.design.tube import Design

Axis = Literal["y", "z"]
Fidelity = Literal["spherical", "planar"]
FIDELITIES: tuple[Fidelity, ...] = ("spherical", "planar")


@dataclass(frozen=True)
class Flexure:
    """One flexure pair: a spherical joint with Eq. 6 stiffnesses and a primary motion limit."""

    arc: float  # arc length from the base, m
    primary: Axis
    k_beta: float  # about y, N·m/rad
    k_gamma: float  # about z
    k_alpha: float  # about x (torsion)
    limit: float  # |primary angle| ≤ limit, rad


@dataclass(frozen=True)
class Body:
    """A rigid body hung from the previous joint (or the base): centre of mass on the tube
    axis at `com` along x from the body frame, principal inertia (Ixx, Iyy, Izz)."""

    mass: float
    com: float
    inertia: tuple[float, float, float]


@dataclass(frozen=True)
class Chain:
    length: float  # tube length L
    pitch: float  # p = L / 2N, joint spacing
    radius: float
    flexures: tuple[Flexure, ...]
    links: tuple[Body, ...]  # 2N + 1 links; link j starts at joint j-1 (link 0 at the base)
    magnet: Body  # one ring magnet, its frame at the ring's centre
    magnet_count: int
    magnet_thickness: float
    dipole_moment: float  # A·m² per magnet, along +x
    fibre_stations: tuple[float, ...]  # FBG station arc lengths
    camera_fov: float  # rad, vertical field of view of the tip camera
    magnet_offset: float = 0.0  # m, the magnet stack's shift along x from its seat at the tip

    @property
    def link_starts(self) -> np.ndarray:
        """Arc length at which each link's frame sits (0 for the base link)."""
        return np.concatenate([[0.0], [f.arc for f in self.flexures]])

    def segment_arcs(self) -> np.ndarray:
        """Arc lengths of the N segment end points (the paper's Δd averages over these)."""
        n_segments = len(self.flexures) // 2
        return self.length * np.arange(1, n_segments + 1) / n_segments

    def locate(self, arc: float) -> tuple[int, float]:
        """The link holding arc length `arc`, and the distance along it from the link frame."""
        link = int(np.searchsorted(self.link_starts, arc, side="right")) - 1
        return link, arc - self.link_starts[link]

    def magnet_centres(self) -> np.ndarray:
        """Arc lengths of the magnet centres, stacked beyond the tip (and the offset)."""
        stack = (np.arange(self.magnet_count) + 0.5) * self.magnet_thickness
        return self.length + self.magnet_offset + stack


def build_chain(
    design: Design, magnet_count: int | None = None, magnet_offset: float = 0.0
) -> Chain:
    mech = mechanics(design)
    n_joints = 2 * design.N
    pitch = design.L / n_joints
    flexures = []
    for j in range(n_joints):
        primary: Axis = "y" if j % 2 == 0 else "z"
        k_y, k_z = (
            (mech.K_primary, mech.K_auxiliary)
            if primary == "y"
            else (mech.K_auxiliary, mech.K_primary)
        )
        flexures.append(
            Flexure(
                arc=(j + 0.5) * pitch,
                primary=primary,
                k_beta=k_y,
                k_gamma=k_z,
                k_alpha=mech.K_torsion,
                limit=mech.theta_i_max,
            )
        )
    # The cut material is spread evenly along the tube: its line density is what matters here.
    line_density = design.density * tube_volume(design) / design.L
    lengths = [pitch / 2] + [pitch] * (n_joints - 1) + [pitch / 2]
    links = tuple(_tube_link(line_density * s, s, design.R, design.r) for s in lengths)
    mag = design.magnets
    count = mag.count if magnet_count is None else magnet_count
    return Chain(
        length=design.L,
        pitch=pitch,
        radius=design.R,
        flexures=tuple(flexures),
        links=links,
        magnet=_ring(mag.mass, mag.outer_radius, mag.inner_radius, mag.thickness),
        magnet_count=count,
        magnet_thickness=mag.thickness,
        dipole_moment=mag.dipole_moment,
        fibre_stations=design.fibre_stations,
        camera_fov=design.camera_fov,
        magnet_offset=magnet_offset,
    )


def _tube_link(mass: float, length: float, R: float, r: float) -> Body:
    """A thick-walled cylinder of `length` along x, frame at its proximal end."""
    radial = (R**2 + r**2) / 4 + length**2 / 12
    return Body(mass, length / 2, (mass * (R**2 + r**2) / 2, mass * radial, mass * radial))


def _ring(mass: float, R: float, r: float, thickness: float) -> Body:
    radial = (R**2 + r**2) / 4 + thickness**2 / 12
    return Body(mass, 0.0, (mass * (R**2 + r**2) / 2, mass * radial, mass * radial))


def first_bending_frequency(chain: Chain, armature: float) -> float:
    """ω1 (rad/s) of the straight tube bending in one flexure plane: the joints of that plane
    (every other joint) carry K_primary; the other series is ~280× stiffer and held rigid.

    M_ij = Σ over bodies beyond both joints of m (c - s_i)(c - s_j) + I, for body centre c.
    """
    joints = [f.arc for f in chain.flexures if f.primary == "y"]
    stiffness = chain.flexures[0].k_beta
    centres, masses, inertias = _bodies_along_axis(chain)
    s = np.array(joints)
    M = np.zeros((len(s), len(s)))
    for c, m, inertia in zip(centres, masses, inertias, strict=True):
        lever = np.where(s < c, c - s, 0.0)  # only joints proximal to the body move it
        M += m * np.outer(lever, lever) + inertia * np.outer(s < c, s < c)
    M += armature * np.eye(len(s))
    K = stiffness * np.eye(len(s))
    return float(np.sqrt(np.min(np.linalg.eigvals(np.linalg.solve(M, K)).real)))


def _bodies_along_axis(chain: Chain) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre-of-mass arc, mass and bending inertia of every link and magnet."""
    centres = [start + link.com for start, link in zip(chain.link_starts, chain.links, strict=True)]
    masses = [link.mass for link in chain.links]
    inertias = [link.inertia[1] for link in chain.links]
    for centre in chain.magnet_centres():
        centres.append(centre)
        masses.append(chain.magnet.mass)
        inertias.append(chain.magnet.inertia[1])
    return np.array(centres), np.array(masses), np.array(inertias)
