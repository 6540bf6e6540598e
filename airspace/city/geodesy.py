"""The city frame's map projection: transverse Mercator on WGS84, centred on the city origin.

x points east and y north, both in metres on the projection plane, with the origin at
(0, 0); z is height (not part of the projection). Uses Krüger's series to sixth order in the
third flattening (Karney 2011, "Transverse Mercator with an accuracy of a few nanometers"), so
forward and inverse agree to nanometres within thousands of kilometres of the central meridian;
the scale on the central meridian is 1, so distances are true to ~5 ppm within 20 km. Pure numpy,
no pyproj. Must not import anything from airspace beyond the standard library and numpy.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["WGS84_A", "WGS84_F", "LocalProjection"]

WGS84_A = 6378137.0  # semi-major axis [m]
WGS84_F = 1.0 / 298.257223563  # flattening

_N = WGS84_F / (2.0 - WGS84_F)
_N2, _N3 = _N * _N, _N**3
_N4, _N5, _N6 = _N**4, _N**5, _N**6
_E = np.sqrt(WGS84_F * (2.0 - WGS84_F))  # first eccentricity
_RECT_A = WGS84_A / (1.0 + _N) * (1.0 + _N2 / 4.0 + _N4 / 64.0 + _N6 / 256.0)

_ALPHA = np.array(
    [
        _N / 2 - 2 * _N2 / 3 + 5 * _N3 / 16 + 41 * _N4 / 180 - 127 * _N5 / 288 + 7891 * _N6 / 37800,
        13 * _N2 / 48 - 3 * _N3 / 5 + 557 * _N4 / 1440 + 281 * _N5 / 630 - 1983433 * _N6 / 1935360,
        61 * _N3 / 240 - 103 * _N4 / 140 + 15061 * _N5 / 26880 + 167603 * _N6 / 181440,
        49561 * _N4 / 161280 - 179 * _N5 / 168 + 6601661 * _N6 / 7257600,
        34729 * _N5 / 80640 - 3418889 * _N6 / 1995840,
        212378941 * _N6 / 319334400,
    ]
)
_BETA = np.array(
    [
        _N / 2 - 2 * _N2 / 3 + 37 * _N3 / 96 - _N4 / 360 - 81 * _N5 / 512 + 96199 * _N6 / 604800,
        _N2 / 48 + _N3 / 15 - 437 * _N4 / 1440 + 46 * _N5 / 105 - 1118711 * _N6 / 3870720,
        17 * _N3 / 480 - 37 * _N4 / 840 - 209 * _N5 / 4480 + 5569 * _N6 / 90720,
        4397 * _N4 / 161280 - 11 * _N5 / 504 - 830251 * _N6 / 7257600,
        4583 * _N5 / 161280 - 108847 * _N6 / 3991680,
        20648693 * _N6 / 638668800,
    ]
)
_J2 = 2.0 * np.arange(1, 7)  # 2j for j = 1..6


def _tau_prime(tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """Tangent of the conformal latitude from the tangent of the geodetic latitude."""
    sig = np.sinh(_E * np.arctanh(_E * tau / np.hypot(1.0, tau)))
    return tau * np.hypot(1.0, sig) - sig * np.hypot(1.0, tau)


def _tm_forward(lat_rad: NDArray[np.float64], dlon_rad: NDArray[np.float64]):
    tau_p = _tau_prime(np.tan(lat_rad))
    xi_p = np.arctan2(tau_p, np.cos(dlon_rad))
    eta_p = np.arcsinh(np.sin(dlon_rad) / np.hypot(tau_p, np.cos(dlon_rad)))
    a = _J2 * xi_p[..., None]
    b = _J2 * eta_p[..., None]
    xi = xi_p + np.sum(_ALPHA * np.sin(a) * np.cosh(b), axis=-1)
    eta = eta_p + np.sum(_ALPHA * np.cos(a) * np.sinh(b), axis=-1)
    return _RECT_A * eta, _RECT_A * xi  # easting, northing


def _tm_inverse(easting: NDArray[np.float64], northing: NDArray[np.float64]):
    xi = northing / _RECT_A
    eta = easting / _RECT_A
    a = _J2 * xi[..., None]
    b = _J2 * eta[..., None]
    xi_p = xi - np.sum(_BETA * np.sin(a) * np.cosh(b), axis=-1)
    eta_p = eta - np.sum(_BETA * np.cos(a) * np.sinh(b), axis=-1)
    sinh_eta = np.sinh(eta_p)
    cos_xi = np.cos(xi_p)
    tau_p0 = np.sin(xi_p) / np.hypot(sinh_eta, cos_xi)
    dlon = np.arctan2(sinh_eta, cos_xi)
    # Newton on tau'(tau) = tau'0 (Karney 2011, eq. 19-21); converges in 2-3 steps.
    e2m = 1.0 - _E * _E
    tau = tau_p0.copy()
    for _ in range(5):
        tp = _tau_prime(tau)
        dtau = (
            (tau_p0 - tp) / np.hypot(1.0, tp) * (1.0 + e2m * tau * tau) / (e2m * np.hypot(1.0, tau))
        )
        tau = tau + dtau
    return np.arctan(tau), dlon


class LocalProjection:
    """Transverse Mercator centred on ``(lat0_deg, lon0_deg)``, scale 1, origin at (0, 0).

    Parameters
    ----------
    lat0_deg, lon0_deg : float
        Geographic origin of the city frame, WGS84 [deg].
    """

    def __init__(self, lat0_deg: float, lon0_deg: float) -> None:
        self.lat0_deg = float(lat0_deg)
        self.lon0_deg = float(lon0_deg)
        _, self._northing0 = _tm_forward(np.array([np.radians(self.lat0_deg)]), np.array([0.0]))

    def from_latlon(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> NDArray[np.float64]:
        """Project geographic coordinates into the city frame.

        Parameters
        ----------
        lat_deg, lon_deg : (k,) float
            WGS84 latitude and longitude [deg].

        Returns
        -------
        (k, 2) float64
            x east, y north [m].
        """
        lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
        dlon = np.radians(np.asarray(lon_deg, dtype=np.float64) - self.lon0_deg)
        dlon = (dlon + np.pi) % (2.0 * np.pi) - np.pi
        e, n = _tm_forward(np.atleast_1d(lat), np.atleast_1d(dlon))
        out = np.stack([e, n - self._northing0[0]], axis=-1)
        return out.reshape(np.broadcast_shapes(lat.shape, dlon.shape) + (2,))

    def to_latlon(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Unproject city-frame coordinates.

        Parameters
        ----------
        x, y : (k,) float
            City frame, east and north [m].

        Returns
        -------
        (k, 2) float64
            Latitude and longitude, WGS84 [deg].
        """
        xa = np.asarray(x, dtype=np.float64)
        ya = np.asarray(y, dtype=np.float64)
        shape = np.broadcast_shapes(xa.shape, ya.shape)
        lat, dlon = _tm_inverse(
            np.atleast_1d(np.broadcast_to(xa, shape)).astype(np.float64),
            np.atleast_1d(np.broadcast_to(ya, shape)) + self._northing0[0],
        )
        lon = (np.degrees(dlon) + self.lon0_deg + 180.0) % 360.0 - 180.0
        return np.stack([np.degrees(lat), lon], axis=-1).reshape(shape + (2,))

    def convergence_deg(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Meridian convergence [deg] at city-frame points: true azimuth = grid azimuth + this.

        The grid azimuth of true north is found by projecting a 1e-6 deg step north; the
        convergence is its negative (checked against PROJ's ``meridian_convergence`` in tests).
        """
        ll = self.to_latlon(x, y)
        p0 = self.from_latlon(ll[..., 0], ll[..., 1])
        p1 = self.from_latlon(ll[..., 0] + 1e-6, ll[..., 1])
        d = p1 - p0
        return -np.degrees(np.arctan2(d[..., 0], d[..., 1]))

