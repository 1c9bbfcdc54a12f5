"""The PaCMag coil system: field model, its inverse, and the wrench on the tip magnets.

`load_coils` gives the coil system; `BiotSavartField` is the exact (slow) field of its
windings, `load_calibration` the fitted (fast) model the plant steps with — both are
`FieldSource`s. `currents_for_field` inverts Eq. 11 within the current limits, and
`magnet_wrench` turns B and ∂B/∂p at the magnets into forces and torques.
"""

from twin.field.biot_savart import BiotSavartField
from twin.field.calibration import load_calibration
from twin.field.coils import CoilPair, CoilSystem, beyond_limits, load_coils
from twin.field.fitted import FittedField
from twin.field.inverse import InverseResult, currents_for_field
from twin.field.source import FieldSource
from twin.field.wrench import check_moments, magnet_wrench

__all__ = [
    "BiotSavartField",
    "CoilPair",
    "CoilSystem",
    "FieldSource",
    "FittedField",
    "InverseResult",
    "beyond_limits",
    "check_moments",
    "currents_for_field",
    "load_calibration",
    "load_coils",
    "magnet_wrench",
]
