"""Stage 4: the sensors — a multicore FBG fibre in the tube's channel with its shape
reconstruction (paper IV-B-1, Fig. 7), and the stereo-vision ground truth (paper IV-A):
rendered from two cameras and triangulated, or an ideal stand-in. Each sensor reads the
plant's true state (or renders the scene it is in) and returns what the real instrument
would: wavelengths, or a polynomial fitted to a centreline cloud."""

from twin.sensors.fbg import FBG, FbgConfig, FbgMeasurement, FbgSensor, Fibre
from twin.sensors.reconstruction import Calibration, FibreShape, ShapeReconstruction, calibrate
from twin.sensors.stereo import RenderedStereo, RenderedStereoConfig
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
    "RenderedStereo",
    "RenderedStereoConfig",
    "ShapeReconstruction",
    "StereoVision",
    "VisionConfig",
    "VisionShape",
    "calibrate",
]
