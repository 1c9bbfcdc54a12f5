"""Stage 3: the paper's quasi-static model (III-A, App. A), independent of MuJoCo.

Forward kinematics and the spatial Jacobian of the shared `Chain`, and the equilibrium of
the tube under gravity and a magnetic field with the flexures' motion limits.
"""

from twin.quasistatic.equilibrium import Equilibrium, Field, QuasiStaticModel
from twin.quasistatic.fields import PolynomialField, linear_field, uniform_field
from twin.quasistatic.kinematics import Frames, Kinematics, build_kinematics, forward

__all__ = [
    "Equilibrium",
    "Field",
    "Frames",
    "Kinematics",
    "PolynomialField",
    "QuasiStaticModel",
    "build_kinematics",
    "forward",
    "linear_field",
    "uniform_field",
]
