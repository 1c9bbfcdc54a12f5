"""Stage 3: the plant — the MuJoCo tube driven by the coil field's wrench on its magnets."""

from twin.plant.plant import Plant, PlantState, StageDrive

__all__ = ["Plant", "PlantState", "StageDrive"]
