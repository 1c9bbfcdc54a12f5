"""A multicore fibre with FBG stations in the tube's working channel (paper IV-B-1, Fig. 7).

Four cores — a centre core and three outer cores at radius r_c — each carry one grating at
every station. From the plant's true curvature at a station each core's strain is
    ε_i = ε_axial − r_c (κ₁ cos θ_i + κ₂ sin θ_i)
and its Bragg shift Δλ/λ_B = (1 − p_e) ε_i + (α + ξ) ΔT (DOMAIN §4). The brief's thermal
strain ε_T is zero here: the fibre lies loose in the channel, secured only at the base
(paper V), so the titanium's expansion does not strain it; the glass's own expansion is in
α. The rigid links do not stretch either, so ε_axial is only the fibre's pre-tension.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from twin.errors import TwinError
from twin.loop import Channel, ReadsTheStateOnly
from twin.sensors.centreline import LinkFrames, gauge_curvatures_on, gauge_links

if TYPE_CHECKING:
    from twin.design.tube import Design
    from twin.model.chain import Chain

PHOTOELASTIC = 0.22  # p_e of silica
BRAGG_CENTRE = 1550e-9  # m
BRAGG_SPACING = 10e-9  # m between stations: each grating on a core needs its own band (WDM)
THERMAL_SENSITIVITY = 10e-12 / BRAGG_CENTRE  # α + ξ, 1/K: ≈ 10 pm/K at 1550 nm


@dataclass(frozen=True)
class Fibre:
    """The fibre as its datasheet describes it: all that the reconstruction may know.

    Core 0 is the centre core; the outer cores sit at `core_radius`, at `core_angles` about
    the fibre axis, measured from the fibre's local y axis toward z (the tube's local axes
    when the fibre is not twisted in the channel).
    """

    core_radius: float  # m
    core_angles: tuple[float, ...]  # rad, outer cores
    stations: tuple[float, ...]  # m, arc length of each grating set from the tube base
    bragg_wavelengths: tuple[float, ...]  # m, each station's unstrained λ_B at ΔT = 0
    photoelastic: float = PHOTOELASTIC
    thermal_sensitivity: float = THERMAL_SENSITIVITY  # 1/K

    @classmethod
    def from_design(cls, design: Design) -> Fibre:
        count = len(design.fibre_stations)
        bands = BRAGG_CENTRE + BRAGG_SPACING * (np.arange(count) - (count - 1) / 2)
        return cls(
            core_radius=design.fibre_core_radius,
            core_angles=design.fibre_core_angles,
            stations=design.fibre_stations,
            bragg_wavelengths=tuple(float(b) for b in bands),
        )

    def core_offsets(self, twist: np.ndarray) -> np.ndarray:
        """(K, C, 2) position of each core in the tube's local (y, z) plane at each station,
        for fibre twist angles `twist` (K,) relative to the tube; the centre core first."""
        angles = np.asarray(self.core_angles)[None, :] + np.asarray(twist)[:, None]
        outer = self.core_radius * np.stack([np.cos(angles), np.sin(angles)], axis=-1)
        return np.concatenate([np.zeros((len(twist), 1, 2)), outer], axis=1)


@dataclass(frozen=True)
class FbgConfig:
    """The installed fibre and its interrogator, including what nobody knows exactly."""

    rate_hz: float = 100.0  # interrogator sample rate (assumed; the paper does not give it)
    noise: float = 1e-12  # m, 1σ wavelength noise per grating (~1 pm, DOMAIN §4)
    twist_offset: float = 0.0  # rad, roll of the fibre relative to the tube at the base
    twist_rate: float = 0.0  # rad/m, further roll along the fibre (it is free in the channel)
    curvature_transfer: float = 1.0  # share of the tube's curvature the loose fibre follows
    axial_strain: float = 0.0  # fibre pre-tension, common to all cores
    temperature_drift: float = 0.0  # K/s, ΔT = drift · t from the reference at t = 0
    seed: int = 0


@dataclass(frozen=True)
class FbgMeasurement:
    time: float
    wavelengths: np.ndarray  # (K stations, C cores) m, the centre core first


def core_strains(
    fibre: Fibre, curvatures: np.ndarray, twist: np.ndarray, axial_strain: float
) -> np.ndarray:
    """(K, C) strain of every core from curvature vectors (K, 2) in the tube's (y, z) axes:
    a core on the side of the centre of curvature is shortened."""
    return axial_strain - np.einsum("kcj,kj->kc", fibre.core_offsets(twist), curvatures)


def bragg_wavelengths(fibre: Fibre, strains: np.ndarray, temperature_change: float) -> np.ndarray:
    """(K, C) reflected wavelengths, Δλ/λ_B = (1 − p_e) ε + (α + ξ) ΔT."""
    relative = (1 - fibre.photoelastic) * strains + fibre.thermal_sensitivity * temperature_change
    return np.asarray(fibre.bragg_wavelengths)[:, None] * (1 + relative)


FBG: Channel[FbgMeasurement] = Channel("fbg")


class FbgSensor(ReadsTheStateOnly):
    """The `Sensor` of the loop: wavelengths of every grating, sampled at `rate_hz`."""

    def __init__(self, chain: Chain, fibre: Fibre, config: FbgConfig = FbgConfig()) -> None:
        self.channel = FBG
        self.rate_hz = config.rate_hz
        self.fibre = fibre
        self.config = config
        self._link_starts = chain.link_starts
        self._stations = np.asarray(fibre.stations)
        # One segment (two pitches) spans one y-primary and one z-primary joint wherever it
        # sits, so the gauge sees both bending planes; it stands for the grating length.
        self.gauge = 2 * chain.pitch
        self._offsets = fibre.core_offsets(self.twist())  # fixed by the config: made once
        self._gauges = gauge_links(self._link_starts, self._stations, self.gauge)
        self._bragg = np.asarray(fibre.bragg_wavelengths)[:, None]
        if np.any(self._stations - self.gauge / 2 < 0) or np.any(
            self._stations + self.gauge / 2 > chain.length
        ):
            raise TwinError(
                f"FBG stations must lie at least {1e3 * self.gauge / 2:.3f} mm (half a segment) "
                f"inside the tube's {1e3 * chain.length:g} mm — move fibre.station_arc_mm"
            )
        self.reset()

    def reset(self) -> None:
        """Restart the noise sequence, so a reset run repeats itself exactly."""
        self._rng = np.random.default_rng(self.config.seed)

    def twist(self) -> np.ndarray:
        """(K,) roll of the fibre's cores relative to the tube at each station."""
        return self.config.twist_offset + self.config.twist_rate * self._stations

    def wavelengths(self, curvatures: np.ndarray, time: float) -> np.ndarray:
        """(K, C) noisy wavelengths for the tube's curvature vectors (K, 2) at the stations."""
        followed = self.config.curvature_transfer * np.asarray(curvatures)
        # core_strains, with the cores' offsets made once
        offsets = self._offsets  # (K, C, 2): the einsum "kcj,kj->kc", written out
        bent = offsets[:, :, 0] * followed[:, None, 0] + offsets[:, :, 1] * followed[:, None, 1]
        strains = self.config.axial_strain - bent
        # bragg_wavelengths, with the Bragg wavelengths made an array once
        fibre, temperature = self.fibre, self.config.temperature_drift * time
        relative = (1 - fibre.photoelastic) * strains + fibre.thermal_sensitivity * temperature
        return self._bragg * (1 + relative) + self._noise()

    def _noise(self) -> np.ndarray:
        """(K, C) wavelength noise of one sample."""
        return self._rng.normal(0.0, self.config.noise, self._offsets.shape[:2])

    def measure(self, truth: LinkFrames) -> FbgMeasurement:
        curvatures = gauge_curvatures_on(truth.link_rotations, self._gauges)
        return FbgMeasurement(truth.time, self.wavelengths(curvatures, truth.time))

    def skip(self, time: float) -> None:
        self._noise()
