"""twin: a MuJoCo digital twin of a magnetically steered compliant continuum manipulator.

The data flows one way around a loop, and the sub-packages are named after its stages:
design -> model (MJCF) -> plant (MuJoCo + coil field) -> sensors -> estimator -> controller
-> coil currents -> plant.
"""

import os
import sys

# The tip camera and the stereo rig render offscreen. MuJoCo picks its GL platform when it
# is first imported; EGL works with or without a display (Mesa's software EGL on machines
# without a GPU), so it is the default here unless the user chose one.
if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")
