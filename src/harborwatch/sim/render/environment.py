"""Lighting and water conditions of one scenario: sun, time of day, haze, water colour, waves, exposure.

All angles are radians in the world frame (x east, y down): ``sun_azimuth`` is the direction FROM the scene
TOWARDS the sun, measured from +x towards +y, so shadows fall along ``sun_azimuth + pi``.

Example::

    >>> env = random_environment(np.random.default_rng(0))
    >>> 0.0 < env.sun_elevation < np.pi / 2
    True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Named water palettes (BGR, uint8): deep navy, dark teal, olive harbor water, brown river/shallow water.
WATER_PALETTES: dict[str, tuple[int, int, int]] = {
    "navy": (52, 34, 20),
    "teal": (50, 46, 20),
    "olive": (34, 44, 34),
    "slate": (46, 42, 36),
    "brown": (40, 58, 66),
}


@dataclass(frozen=True)
class Environment:
    """Conditions shared by every frame of a scenario.

    ``sun_azimuth`` rad (towards the sun), ``sun_elevation`` rad above the horizon, ``time_of_day`` hours
    (0-24), ``haze`` 0 (clear) .. 1 (milky), ``water_tint`` BGR uint8 base colour of deep water,
    ``water_variation`` 0..1 strength of large colour gradients and patches, ``wave_amplitude`` 0..1 of the
    mottled small-wave texture, ``wind_direction`` rad (waves crest across it), ``wave_length`` m of the
    dominant small waves, ``glint`` 0..1 strength of sun glint, ``shallow`` 0..1 brown shallow patches near
    land, ``light_color`` BGR multipliers of the sunlight (warm at low sun), ``exposure`` global gain.
    """

    sun_azimuth: float = 0.8
    sun_elevation: float = 0.9
    time_of_day: float = 12.0
    haze: float = 0.1
    water_tint: tuple = WATER_PALETTES["navy"]
    water_variation: float = 0.5
    wave_amplitude: float = 0.5
    wind_direction: float = 0.3
    wave_length: float = 3.0
    glint: float = 0.5
    shallow: float = 0.3
    light_color: tuple = (1.0, 1.0, 1.0)
    exposure: float = 1.0

    @property
    def shadow_direction(self) -> np.ndarray:
        """(2,) unit vector in the world frame along which shadows fall (away from the sun)."""
        return np.array([np.cos(self.sun_azimuth + np.pi), np.sin(self.sun_azimuth + np.pi)])

    def shadow_length(self, height: float) -> float:
        """Length (m) of the shadow of something ``height`` metres tall on the water, capped at 2.2x height."""
        return float(height / max(np.tan(self.sun_elevation), 1.0 / 2.2))


def sun_elevation_at(time_of_day: float, noon_elevation: float) -> float:
    """Sun elevation (rad) at ``time_of_day`` hours for a day of 06:00-18:00 peaking at ``noon_elevation``;
    clamped to at least 12 degrees (we do not render dawn, dusk or night)."""
    s = np.sin(np.pi * (time_of_day - 6.0) / 12.0)
    return float(max(np.deg2rad(12.0), noon_elevation * max(s, 0.0)))


def random_environment(rng: np.random.Generator) -> Environment:
    """Random daylight conditions: time 07:00-17:30, any sun azimuth, water palette jittered, haze more likely
    at low sun, warm light in the morning and evening.  Deterministic given ``rng``."""
    tod = float(rng.uniform(7.0, 17.5))
    noon = float(np.deg2rad(rng.uniform(35, 75)))
    elev = sun_elevation_at(tod, noon)
    low = 1.0 - min(1.0, elev / np.deg2rad(35))           # 1 at the horizon, 0 when the sun is high
    name = str(rng.choice(list(WATER_PALETTES), p=[0.3, 0.25, 0.2, 0.15, 0.1]))
    base = np.array(WATER_PALETTES[name], float) * rng.uniform(0.7, 1.25) + rng.normal(0, 4, 3)
    tint = tuple(int(v) for v in np.clip(base, 6, 120))
    warm = 0.25 * low * rng.uniform(0.3, 1.0)
    light = (1.0 - warm * 0.8, 1.0 - warm * 0.2, 1.0 + warm * 0.3)
    haze = float(np.clip(0.25 * rng.beta(1.3, 6.0) + 0.12 * low * rng.random(), 0.0, 0.4))
    return Environment(
        sun_azimuth=float(rng.uniform(-np.pi, np.pi)), sun_elevation=elev, time_of_day=tod, haze=haze,
        water_tint=tint, water_variation=float(rng.uniform(0.2, 1.0)), wave_amplitude=float(rng.uniform(0.15, 1.0)),
        wind_direction=float(rng.uniform(-np.pi, np.pi)), wave_length=float(rng.uniform(1.5, 6.0)),
        glint=float(rng.uniform(0.1, 1.0)), shallow=float(rng.uniform(0.0, 0.8) if name != "brown" else 0.8),
        light_color=tuple(float(v) for v in light), exposure=float(rng.uniform(0.85, 1.2)))
