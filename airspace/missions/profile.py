"""Leg routes of mission helicopters and the nominal (traffic-free) time to fly them.

A leg is three waypoints ``(x, y, z, v_ref)``: a hover climb over the origin pad to the cruise
height, the cruise to a point over the destination, and a vertical descent to the pad (skid
height ``pad_clearance_m`` above it). The cruise height is ``cruise_agl_m`` above ground, raised
to ``rooftop_clearance_m`` above the highest rooftop within ``clearance_radius_m`` of the ground
track, and capped at ``max_cruise_m`` (or the world's ceiling).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from airspace.components import ROUTE_K

F64 = NDArray[np.float64]


def plan_legs(city, spec, o_xy: F64, o_z: F64, d_xy: F64, d_z: F64):
    """Routes of ``n`` legs at once.

    Parameters
    ----------
    city : airspace.city.City
    spec : MissionsSpec
    o_xy, d_xy : (n, 2) float64
        Origin and destination pads [m].
    o_z, d_z : (n,) float64
        Pad heights [m] (roof or ground).

    Returns
    -------
    wp : (n, ROUTE_K, 4) float64
    length : (n,) float64
        3-D length of the leg [m].
    z_c : (n,) float64
        Cruise height [m].
    """
    n = len(o_xy)
    ground = city.ground_z_m
    top = city.max_height_along(o_xy, d_xy, radius_m=spec.clearance_radius_m) if n else np.zeros(0)
    z_c = np.maximum(ground + spec.cruise_agl_m, top + spec.rooftop_clearance_m)
    cap = spec.max_cruise_m if spec.max_cruise_m is not None else float(city.bounds[1, 2])
    z_c = np.minimum(z_c, cap)
    z_c = np.maximum(z_c, np.maximum(o_z, d_z) + spec.liftoff_height_m)
    land = d_z + spec.pad_clearance_m
    wp = np.zeros((n, ROUTE_K, 4))
    wp[:, 0, :2], wp[:, 0, 2], wp[:, 0, 3] = o_xy, z_c, 0.0
    wp[:, 1, :2], wp[:, 1, 2], wp[:, 1, 3] = d_xy, z_c, spec.cruise_speed_mps
    wp[:, 2, :2], wp[:, 2, 2], wp[:, 2, 3] = d_xy, land, 0.0
    dh = np.linalg.norm(d_xy - o_xy, axis=1)
    length = (z_c - o_z) + dh + (z_c - land)
    return wp, length, z_c


def vertical_time_s(dz: F64, v_max: float, k_z: float, dz_switch: float, a_z: float) -> F64:
    """Time for the altitude loop ``vz_ref = clip(k_z dz, +-v_max)`` to close ``dz`` to the switch.

    Constant rate ``v_max`` while ``dz > v_max / k_z``, then the exponential tail
    ``ln((v_max/k_z) / dz_switch) / k_z``, plus ``v_max / (2 a_z)`` for the vertical acceleration.
    """
    dz = np.abs(np.asarray(dz, float))
    sat = v_max / k_z
    t = np.where(dz > sat, (dz - sat) / v_max + math.log(sat / dz_switch) / k_z,
                 np.log(np.maximum(dz, dz_switch) / dz_switch) / k_z)  # fmt: skip
    return t + v_max / (2.0 * a_z)


def horizontal_time_s(d: F64, v: float, a_acc: float, a_dec: float, k_v: float) -> F64:
    """Rest-to-rest time over ``d`` with speed ``v``, acceleration ``a_acc``, braking ``a_dec``.

    Trapezoidal (or triangular) profile, plus the tail of the speed loop ``a_x = k_v (v - V)``
    that saturates at ``a_acc``: the last ``a_acc / k_v`` of speed closes exponentially, which
    costs about ``(a_acc / k_v) / (2 a_acc) = 1 / (2 k_v)`` seconds more than a constant
    acceleration (the distance it loses at cruise speed). The last ``arrive`` metres are not
    flown: the waypoint switches within that radius; the caller subtracts it from ``d``.
    """
    d = np.maximum(np.asarray(d, float), 0.0)
    d_ramp = v * v / (2 * a_acc) + v * v / (2 * a_dec)
    trap = d / v + v / (2 * a_acc) + v / (2 * a_dec)
    v_peak = np.sqrt(2 * d * a_acc * a_dec / (a_acc + a_dec))
    tri = v_peak / a_acc + v_peak / a_dec
    tail = np.where(d > d_ramp, 1.0 / (2.0 * k_v), 0.0)
    return np.where(d > d_ramp, trap, tri) + tail


def nominal_leg_s(dh: F64, z_from: F64, z_c: F64, z_to: F64, env: dict, ck, v: float) -> F64:
    """Traffic-free time of legs: climb + cruise + descent (to the leg-done switch) [s].

    ``env`` holds the aircraft type's ``accel_max``, ``climb_max``, ``descent_max`` and
    ``vz_accel_max`` (scalars); ``ck`` is the scenario's ``course_keeping``.
    """
    up = vertical_time_s(z_c - z_from, env["climb_max"], ck.k_z_per_s, ck.dz_switch_m,
                         env["vz_accel_max"])  # fmt: skip
    down = vertical_time_s(z_c - z_to, env["descent_max"], ck.k_z_per_s, ck.dz_switch_m,
                           env["vz_accel_max"])  # fmt: skip
    a = env["accel_max"]
    hor = horizontal_time_s(np.asarray(dh) - ck.arrive_radius_m, v, a, ck.decel_fraction * a,
                            ck.k_v_per_s)  # fmt: skip
    return up + hor + down
