"""Stage 1: the notched-tube design (paper Section II) and its engineering report."""

from twin.design.mechanics import Mechanics, mechanics
from twin.design.tube import Design, load_design

__all__ = ["Design", "Mechanics", "load_design", "mechanics"]
