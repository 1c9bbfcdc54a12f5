"""The interactive browser viewer (viser): the same sim loop as headless runs, drawn live."""

from twin.viewer.app import Snapshot, Viewer
from twin.viewer.session import Session, free_steering, from_scenario

__all__ = ["Session", "Snapshot", "Viewer", "free_steering", "from_scenario"]
