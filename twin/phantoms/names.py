"""Names of the MuJoCo elements a phantom adds to a scene: one place, so nothing drifts."""

from __future__ import annotations


def body(phantom: str) -> str:
    return f"phantom_{phantom}"


def visual_mesh(phantom: str) -> str:
    return f"phantom_{phantom}_visual"


def visual_geom(phantom: str) -> str:
    return f"phantom_{phantom}_visual"


def hull_mesh(phantom: str, k: int) -> str:
    return f"phantom_{phantom}_hull{k:04d}"


def hull_geom(phantom: str, k: int) -> str:
    return f"phantom_{phantom}_hull{k:04d}"


def target_site(phantom: str, target: str) -> str:
    return f"phantom_{phantom}_target_{target}"


def entry_site(phantom: str) -> str:
    return f"phantom_{phantom}_entry"
