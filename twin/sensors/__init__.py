"""Stage 4: the sensors — a multicore FBG fibre in the tube's channel with its shape
reconstruction (paper IV-B-1, Fig. 7), and a stereo-vision stand-in for the ground truth
(paper IV-A). Each sensor reads only the plant's true state and returns what the real
instrument would: wavelengths, or a polynomial fitted to a noisy point cloud."""

from twin.sensors.fbg import FBG, FbgConfig, FbgMeasurement, FbgSensor, Fibre
from twin.sensors.reconstruction import Calibration, FibreShape, ShapeReconstruction, calibrate
from twin.sensors.vision import VISION, StereoVision, VisionConfig, VisionShape

__all__ = [
    "FBG",
    "VISION",
    "Calibration",
    "FbgConfig",
    "FbgMeasurement",
    "FbgSensor",
    "Fibre",
    "FibreShape",
    "ShapeReconstruction",
    "StereoVision",
    "VisionConfig",
    "VisionShape",
    "calibrate",
]
