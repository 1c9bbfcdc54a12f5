"""Where the committed assets live."""

from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
ASSETS = REPO / "assets"
DESIGNS = ASSETS / "designs"
MJCF = ASSETS / "mjcf"
SCENARIOS = REPO / "scenarios"
COILS = ASSETS / "coils"
CALIBRATION = ASSETS / "calibration"
