"""The names of the MJCF elements the twin reads and writes, in one place.

The builders name elements with these, and the plant, the sensors, the viewer and the tests
find them with the same: a name typed twice is a name that drifts. Phantoms name theirs in
`twin.phantoms.names`."""

from __future__ import annotations

MOUNT = "mount"  # body: the tube's base holder (configuration and tilt)
HOLDER = "holder"  # geom of the mount
STAGE = "stage"  # body, slide joint and position actuator of the insertion stage
TIP = "tip"  # site on the tube axis at its distal end
TIP_CAMERA = "tip_camera"  # camera in the working channel, looking along the tube
TIP_LIGHT = "tip_light"  # the endoscope's LED beside it
WALL_FORCE = "wall_force"  # contact sensor: net force of the phantoms' walls on the tube
WALL_DEPTH = "wall_depth"  # contact sensor: the deepest tube-wall contact


def link(j: int) -> str:
    """Body (and its drawn capsule geom) of link j: 0 is the base link, 2N the last."""
    return f"link{j:02d}"


def collider(j: int) -> str:
    """Capsule geom on link j that collides for it and the links after it up to the next
    collider (`mjcf.COLLIDER_LINKS`)."""
    return f"collider{j:02d}"


def segment(k: int) -> str:
    """Site at the distal end of segment k (shape metrics compare these)."""
    return f"segment{k:02d}"


def magnet(k: int) -> str:
    """Body, site and geom of tip magnet k, 0 the proximal one."""
    return f"magnet{k}"


def fbg_station(k: int) -> str:
    """Site of FBG station k on the fibre (the tube's bore)."""
    return f"fbg{k}"


def flexure_joint(j: int, angle: str) -> str:
    """Hinge `angle` (alpha, beta or gamma) of flexure pair j."""
    return f"f{j:02d}_{angle}"
