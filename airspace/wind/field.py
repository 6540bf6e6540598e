"""The wind field: the ``wind:`` section as an :class:`~airspace.systems.air.AirMass`.

Vectorised over aircraft (numpy); no loop over agents. The mean wind blows toward
``-(sin from, cos from)`` in the city frame (x east, y north), scaled by the height profile;
gusts are frozen turbulence carried along with the mean wind at the reference height.
"""

from __future__ import annotations

import numpy as np

from airspace.systems.air import AirMass
from airspace.wind.spec import WindSpec


class WindField(AirMass):
    """A horizontal wind: direction, speed at a reference height, height profile, gusts."""

    moving = True

    def __init__(self, spec: WindSpec, rng: np.random.Generator | None = None) -> None:
        self.spec = spec
        th = np.deg2rad(spec.from_deg)
        #: unit vector the wind blows toward (x east, y north)
        self.toward = np.array([-np.sin(th), -np.cos(th)])
        self.toward[np.abs(self.toward) < 1e-12] = 0.0  # exact for the compass points
        self.mean_ref = spec.speed_mps * self.toward  # (2,) at the reference height [m/s]
        g = spec.gusts
        self.gusty = g.std_mps > 0.0
        if self.gusty:
            rng = rng if rng is not None else np.random.default_rng(0)
            k = g.waves
            ang = rng.uniform(0.0, 2.0 * np.pi, k)
            wavelength = g.length_m * rng.uniform(0.5, 2.0, k)
            self.wavevec = (2.0 * np.pi / wavelength)[:, None] * np.c_[np.cos(ang), np.sin(ang)]
            self.phase = rng.uniform(0.0, 2.0 * np.pi, (2, k))  # per horizontal component
            # var of a cos(uniform phase) is a^2 / 2: k waves of amplitude a give std_mps^2
            self.amp = g.std_mps * np.sqrt(2.0 / k)

    def factor(self, z: np.ndarray) -> np.ndarray:
        """(n,) the height profile: wind speed at heights ``z`` over the reference speed."""
        s = self.spec
        z = np.asarray(z, np.float64)
        if s.profile == "uniform":
            return np.ones_like(z)
        if s.profile == "power":
            return (np.maximum(z, 0.0) / s.ref_height_m) ** s.exponent
        z0 = s.roughness_m
        return np.log(np.maximum(z, z0) / z0) / np.log(s.ref_height_m / z0)

    def sample(self, pos: np.ndarray, t_s) -> np.ndarray:
        """(n, 3) wind at ``pos`` (n, 3) at ``t_s`` (a time, or one per row) [m/s]."""
        pos = np.asarray(pos, np.float64).reshape(-1, 3)
        w = np.zeros((len(pos), 3))
        w[:, :2] = self.mean_ref
        if self.gusty:  # frozen turbulence advected with the mean wind
            xi = pos[:, :2] - self.mean_ref * np.reshape(t_s, (-1, 1))
            arg = xi @ self.wavevec.T  # (n, k)
            w[:, 0] += self.amp * np.cos(arg + self.phase[0]).sum(axis=1)
            w[:, 1] += self.amp * np.cos(arg + self.phase[1]).sum(axis=1)
        w[:, :2] *= self.factor(pos[:, 2])[:, None]
        return w
