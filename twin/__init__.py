"""twin: a MuJoCo digital twin of a magnetically steered compliant continuum manipulator.

The data flows one way around a loop, and the sub-packages are named after its stages:
design -> model (MJCF) -> plant (MuJoCo + coil field) -> sensors -> estimator -> controller
-> coil currents -> plant.
"""
