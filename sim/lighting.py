"""Light and weather settings: sun, ambient, sky, fog, precipitation and sensor noise per condition."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from mission.schema import TimeOfDay, Weather


@dataclass(frozen=True)
class Conditions:
    """Everything the renderer needs to know about light and weather (linear RGB, 0-1)."""

    sun_direction: tuple[float, float, float]
    sun_rgb: tuple[float, float, float]
    ambient_rgb: tuple[float, float, float]
    sky_zenith: tuple[float, float, float]
    sky_horizon: tuple[float, float, float]
    fog_density: float = 0.0          # extinction coefficient beta (1/m)
    fog_rgb: tuple[float, float, float] = (0.7, 0.72, 0.75)
    snow_cover: float = 0.0           # 0-1 whitening of upward-facing static surfaces
    rain: float = 0.0                 # 0-1 streak strength
    snow: float = 0.0                 # 0-1 flake strength
    street_lights: float = 0.0        # 0-1 strength of sodium street lights
    exposure: float = 1.0             # camera gain
    noise_std: float = 0.006          # sensor read noise (fraction of full scale) before gain
    depth_noise_rel: float = 0.004    # relative std of depth noise
    saturation: float = 1.0
    shadows: bool = True


def _sun(elevation_deg: float, azimuth_rad: float) -> tuple[float, float, float]:
    el = math.radians(elevation_deg)
    return (math.cos(el) * math.cos(azimuth_rad), math.cos(el) * math.sin(azimuth_rad), math.sin(el))


def conditions_for(weather: Weather, time_of_day: TimeOfDay, seed: int) -> Conditions:
    """Conditions of a scenario; the sun's azimuth (and so the shadows) follows the world seed."""
    rng = np.random.default_rng([seed, 0x5B17])
    azimuth = float(rng.uniform(-math.pi, math.pi))
    if time_of_day == "day":
        c = Conditions(_sun(float(rng.uniform(45, 65)), azimuth), (0.95, 0.92, 0.85), (0.40, 0.43, 0.48),
                       (0.30, 0.50, 0.85), (0.72, 0.80, 0.90))
    elif time_of_day == "dusk":
        c = Conditions(_sun(float(rng.uniform(8, 14)), azimuth), (0.85, 0.52, 0.30), (0.20, 0.19, 0.24),
                       (0.20, 0.24, 0.42), (0.90, 0.55, 0.38), street_lights=0.35, exposure=1.5,
                       noise_std=0.012, saturation=0.9)
    else:
        c = Conditions(_sun(40.0, azimuth), (0.05, 0.055, 0.075), (0.030, 0.034, 0.050),
                       (0.008, 0.012, 0.028), (0.030, 0.034, 0.050), street_lights=0.7, exposure=3.0,
                       noise_std=0.018, depth_noise_rel=0.006, saturation=0.75, shadows=False)
    level = max(c.ambient_rgb) + max(c.sun_rgb) * c.sun_direction[2]
    if weather == "fog":
        c = replace(c, fog_density=0.016, sun_rgb=tuple(v * 0.35 for v in c.sun_rgb),  # type: ignore[arg-type]
                    ambient_rgb=tuple(v * 1.15 for v in c.ambient_rgb),  # type: ignore[arg-type]
                    fog_rgb=tuple(min(1.0, 0.95 * level) * w for w in (0.92, 0.93, 0.95)),  # type: ignore[arg-type]
                    saturation=c.saturation * 0.8, depth_noise_rel=c.depth_noise_rel * 2)
    elif weather == "rain":
        c = replace(c, fog_density=0.005, rain=0.8, sun_rgb=tuple(v * 0.3 for v in c.sun_rgb),  # type: ignore[arg-type]
                    ambient_rgb=tuple(v * 0.95 for v in c.ambient_rgb),  # type: ignore[arg-type]
                    fog_rgb=tuple(0.7 * level * w for w in (0.85, 0.88, 0.92)),  # type: ignore[arg-type]
                    saturation=c.saturation * 0.75, depth_noise_rel=c.depth_noise_rel * 2.5)
    elif weather == "snow":
        c = replace(c, fog_density=0.006, snow=0.9, snow_cover=0.75,
                    sun_rgb=tuple(v * 0.55 for v in c.sun_rgb),  # type: ignore[arg-type]
                    fog_rgb=tuple(0.9 * level * w for w in (0.94, 0.95, 0.98)),  # type: ignore[arg-type]
                    saturation=c.saturation * 0.85, depth_noise_rel=c.depth_noise_rel * 2)
    sky_scale = 0.6 if weather in ("rain", "snow") else 1.0
    if weather != "clear":
        grey = np.array(c.fog_rgb)
        c = replace(c, sky_zenith=tuple(float(v) for v in 0.5 * np.array(c.sky_zenith) * sky_scale + 0.5 * grey),
                    sky_horizon=tuple(float(v) for v in grey), shadows=c.shadows and weather != "fog")
    return c
