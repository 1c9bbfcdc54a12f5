"""Forward kinematics (Eqs. 15–16) and the spatial Jacobian (Eqs. 17–22) of the tube chain.

The chain is the shared `Chain`: 2N flexure joints at arc (j + ½)p, each a spherical joint
R_j = Ry(β_j)·Rz(γ_j)·Rx(α_j) (Eq. 15) followed by a rigid link along the new x. The
generalised coordinates are ordered joint by joint, (β, γ, α) per joint for the `spherical`
fidelity and the primary angle alone for `planar` — the same order as MuJoCo's qpos for the
model that `twin.model.mjcf` builds from the same chain, so the two can be compared directly.

Everything is vectorised over joints: the running rotation Π R_j is a prefix product, done as
a Hillis–Steele scan (log₂ 2N batched 3×3 products) instead of a Python loop over joints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.errors import TwinError
from twin.model.chain import Chain, Fidelity
from twin.model.mjcf import Configuration, tilted_mount

# Angle slots of a joint, in the order of Eq. 15 and of the MuJoCo hinges.
BETA, GAMMA, ALPHA = 0, 1, 2
# The local axis (x = 0, y = 1, z = 2) each slot turns about (Eq. 18).
_LOCAL_AXIS = np.array([1, 2, 0])


@dataclass(frozen=True)
class Kinematics:
    """The chain's geometry, stiffness and mass in the arrays the solver works with."""

    fidelity: Fidelity
    pitch: float
    base_rotation: np.ndarray  # (3, 3) mount orientation in the world
    base_position: np.ndarray  # (3,)
    dof_joint: np.ndarray  # (n,) joint index of each generalised coordinate
    dof_slot: np.ndarray  # (n,) BETA, GAMMA or ALPHA
    dof_index: np.ndarray  # (n,) 3·joint + slot, the coordinate's place among all 6N angles
    stiffness: np.ndarray  # (n,) N·m/rad, Eq. 6
    primary: np.ndarray  # (n,) bool: the limited primary angle of its joint
    limit: np.ndarray  # (n,) rad; inf where the angle is not limited
    reach: np.ndarray  # (2N,) distance from a link's frame to the next joint
    link_mass: np.ndarray  # (2N + 1,)
    link_com: np.ndarray  # (2N + 1,) COM offset along the link's x
    magnet_mass: float
    magnet_offset: np.ndarray  # (M,) magnet centres along the last link's x
    tip_offset: float  # the tube tip (arc L) along the last link's x
    dipole_moment: float  # A·m² per magnet, along the magnet's +x

    @property
    def frame_arrays(
        self,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What the compiled frames (Eqs. 15–16) need after q, in the kernels' order."""
        return (
            self.dof_joint,
            self.dof_slot,
            self.base_rotation,
            self.base_position,
            self.reach,
            self.link_com,
            self.magnet_offset,
        )

    @property
    def n_dof(self) -> int:
        return len(self.dof_joint)

    @property
    def n_joints(self) -> int:
        return len(self.reach)

    @property
    def n_segments(self) -> int:
        return self.n_joints // 2


def build_kinematics(
    chain: Chain,
    fidelity: Fidelity = "spherical",
    configuration: Configuration = "vertical",
    base_tilt: float = 0.0,
) -> Kinematics:
    """Arrays of `chain`, mounted as the MuJoCo model mounts it (`twin.model.mjcf`), with
    the base tilted by `base_tilt` rad as `ModelOptions.base_tilt` tilts the plant's."""
    if fidelity not in ("spherical", "planar"):
        raise TwinError(f"unknown fidelity '{fidelity}' — use 'spherical' or 'planar'")
    joints, slots, stiffness, primary, limit = [], [], [], [], []
    for j, flexure in enumerate(chain.flexures):
        primary_slot = BETA if flexure.primary == "y" else GAMMA
        gains = {BETA: flexure.k_beta, GAMMA: flexure.k_gamma, ALPHA: flexure.k_alpha}
        kept = (BETA, GAMMA, ALPHA) if fidelity == "spherical" else (primary_slot,)
        for slot in kept:
            joints.append(j)
            slots.append(slot)
            stiffness.append(gains[slot])
            primary.append(slot == primary_slot)
            limit.append(flexure.limit if slot == primary_slot else np.inf)
    starts = chain.link_starts
    mount, position = tilted_mount(configuration, chain.length, base_tilt)
    return Kinematics(
        fidelity=fidelity,
        pitch=chain.pitch,
        base_rotation=quat_to_matrix(mount),
        base_position=position,
        dof_joint=np.array(joints),
        dof_slot=np.array(slots),
        dof_index=3 * np.array(joints) + np.array(slots),
        stiffness=np.array(stiffness),
        primary=np.array(primary),
        limit=np.array(limit),
        reach=np.diff(starts),
        link_mass=np.array([link.mass for link in chain.links]),
        link_com=np.array([link.com for link in chain.links]),
        magnet_mass=chain.magnet.mass,
        magnet_offset=chain.magnet_centres() - starts[-1],
        tip_offset=chain.length - starts[-1],
        dipole_moment=chain.dipole_moment,
    )


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z), MuJoCo's convention."""
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True)
class Frames:
    """The chain at one configuration q, in world coordinates."""

    rotation: np.ndarray  # (2N + 1, 3, 3) orientation of each link (link 0 = base)
    joint: np.ndarray  # (2N, 3) joint points r_j (Eq. 16); link j + 1 starts at r_j
    axis: np.ndarray  # (n, 3) world rotation axis ω of each generalised coordinate
    com: np.ndarray  # (2N + 1, 3) link centres of mass
    magnet: np.ndarray  # (M, 3) magnet centres
    magnet_axis: np.ndarray  # (3,) the magnets' common +x (dipole direction)

    @property
    def tip_rotation(self) -> np.ndarray:
        return self.rotation[-1]


def joint_angles(kin: Kinematics, q: np.ndarray) -> np.ndarray:
    """(2N, 3) angles (β, γ, α) of every joint; the planar fidelity fills the others with 0."""
    if kin.fidelity == "spherical":
        return q.reshape(kin.n_joints, 3)
    angles = np.zeros((kin.n_joints, 3))
    angles[kin.dof_joint, kin.dof_slot] = q
    return angles


def joint_rotations(cos: np.ndarray, sin: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Eq. 15: R = Ry(β)·Rz(γ)·Rx(α) for each row (β, γ, α), from their cosines and sines."""
    cb, cg, ca = cos.T
    sb, sg, sa = sin.T
    R = np.empty((len(cos), 3, 3)) if out is None else out
    cb_sg = cb * sg
    sb_sg = sb * sg
    R[:, 0, 0] = cb * cg
    R[:, 0, 1] = sa * sb - ca * cb_sg
    R[:, 0, 2] = ca * sb + sa * cb_sg
    R[:, 1, 0] = sg
    R[:, 1, 1] = ca * cg
    R[:, 1, 2] = -sa * cg
    R[:, 2, 0] = -sb * cg
    R[:, 2, 1] = sa * cb + ca * sb_sg
    R[:, 2, 2] = ca * cb - sa * sb_sg
    return R


def prefix_products(R: np.ndarray) -> np.ndarray:
    """In place, R_j ← R_0·R_1···R_j (Hillis–Steele scan: log₂ n batched 3×3 products)."""
    shift = 1
    while shift < len(R):
        R[shift:] = R[:-shift] @ R[shift:]
        shift *= 2
    return R


def forward(kin: Kinematics, q: np.ndarray) -> Frames:
    """Eqs. 15–16: orientation of every link, joint points, hinge axes, COMs and magnets.

    The running product base·R_0···R_j is one scan over [base, R_0, …, R_{2N−1}]; the link
    origins are one cumulative sum of the links' x axes times their lengths.
    """
    angles = joint_angles(kin, q)
    cos, sin = np.cos(angles), np.sin(angles)
    rotation = np.empty((kin.n_joints + 1, 3, 3))
    rotation[0] = kin.base_rotation
    joint_rotations(cos, sin, out=rotation[1:])
    prefix_products(rotation)
    x_axes = rotation[:, :, 0]
    steps = np.empty((kin.n_joints + 1, 3))
    steps[0] = kin.base_position
    np.multiply(x_axes[:-1], kin.reach[:, None], out=steps[1:])
    origin = np.cumsum(steps, axis=0)  # link j's frame; link j + 1 starts at joint j
    joint = origin[1:]
    return Frames(
        rotation=rotation,
        joint=joint,
        axis=_hinge_axes(kin, rotation, cos[:, BETA], sin[:, BETA]),
        com=origin + x_axes * kin.link_com[:, None],
        magnet=joint[-1] + kin.magnet_offset[:, None] * x_axes[-1],
        magnet_axis=x_axes[-1],
    )


def _hinge_axes(
    kin: Kinematics, rotation: np.ndarray, cos_beta: np.ndarray, sin_beta: np.ndarray
) -> np.ndarray:
    """World axis of each hinge (Eq. 18 rotated into the world, as Ad does in Eq. 22).

    β turns about the incoming link's y; γ about z after β; α about x after β and γ, which
    is the outgoing link's x because Rx(α) leaves x fixed.
    """
    before = rotation[:-1]
    axes = np.empty((kin.n_joints, 3, 3))  # (joint, slot, xyz)
    axes[:, BETA] = before[:, :, 1]
    axes[:, GAMMA] = before[:, :, 0] * sin_beta[:, None] + before[:, :, 2] * cos_beta[:, None]
    axes[:, ALPHA] = rotation[1:, :, 0]
    if kin.fidelity == "spherical":
        return axes.reshape(-1, 3)
    return axes.reshape(-1, 3)[kin.dof_index]


def hinge_points(kin: Kinematics, frames: Frames) -> np.ndarray:
    """(n, 3) the point each generalised coordinate rotates about: its joint's r_j."""
    return frames.joint[kin.dof_joint]


def tip_position(kin: Kinematics, frames: Frames) -> np.ndarray:
    """The tube tip (arc L, the `tip` site of the MuJoCo model)."""
    return frames.joint[-1] + kin.tip_offset * frames.rotation[-1][:, 0]


def segment_positions(kin: Kinematics, frames: Frames) -> np.ndarray:
    """(N, 3) end points of the N segments (arc 2p·(i + 1)); the paper's Δd averages these.

    Segment i ends half a pitch beyond its second joint 2i + 1, on link 2i + 2; the last one
    is the tip.
    """
    second = np.arange(1, kin.n_joints, 2)
    return frames.joint[second] + 0.5 * kin.pitch * frames.rotation[second + 1][:, :, 0]


def adjoint(rotation: np.ndarray, position: np.ndarray) -> np.ndarray:
    """Ad(T) of T = (R, t) for twists ordered (v, ω): [[R, [t]×R], [0, R]]; batched."""
    R = np.asarray(rotation)
    t = np.asarray(position)
    Ad = np.zeros((*R.shape[:-2], 6, 6))
    Ad[..., :3, :3] = R
    Ad[..., 3:, 3:] = R
    Ad[..., :3, 3:] = skew(t) @ R
    return Ad


def skew(v: np.ndarray) -> np.ndarray:
    """[v]× for a vector or a stack of vectors."""
    v = np.asarray(v)
    S = np.zeros((*v.shape[:-1], 3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def spatial_jacobian(kin: Kinematics, q: np.ndarray) -> np.ndarray:
    """Eqs. 17–22: the (6, n) spatial manipulator Jacobian, columns ξ' = Ad(T_d)·ξ_d.

    T_d is the frame a hinge turns in (its joint point r_j, oriented as the chain is just
    before that hinge); in that frame the hinge is the unit twist ξ = (p × ω, ω) with p = 0
    and ω its local axis (Eqs. 17–19). Ordered (v, ω): a body point p distal of every
    column moves as ṗ = Σ (v_d + ω_d × p) q̇_d.
    """
    angles = joint_angles(kin, q)
    frames = forward(kin, q)
    # The hinge frame: rotations of the earlier hinges of the same joint applied (Eq. 22).
    before = angles[kin.dof_joint].copy()
    before[kin.dof_slot <= BETA, BETA] = 0.0
    before[kin.dof_slot <= GAMMA, GAMMA] = 0.0
    before[:, ALPHA] = 0.0
    hinge_rotation = frames.rotation[kin.dof_joint] @ joint_rotations(
        np.cos(before), np.sin(before)
    )
    local = np.zeros((kin.n_dof, 6))
    local[np.arange(kin.n_dof), 3 + _LOCAL_AXIS[kin.dof_slot]] = 1.0  # Eq. 19, p = 0
    Ad = adjoint(hinge_rotation, hinge_points(kin, frames))
    return np.einsum("nij,nj->in", Ad, local)
