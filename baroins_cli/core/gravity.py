"""WGS-84 normal gravity (Somigliana) with the standard height correction.

References: NIMA TR8350.2, "Department of Defense World Geodetic System 1984", 3rd ed.,
eq. 4-1 (Somigliana) and eq. 4-3 (height correction, 2nd order in h).
"""
from __future__ import annotations

import numpy as np

A_M = 6378137.0                    # semi-major axis
F = 1.0 / 298.257223563            # flattening
GE_MPS2 = 9.7803253359             # normal gravity at the equator
K = 0.00193185265241               # Somigliana constant
E2 = 0.00669437999013              # first eccentricity squared
M = 0.00344978650684               # omega^2 a^2 b / GM
#: standard gravity (CGPM 1901; the "g" of accelerometer ranges, mg units and impact
#: thresholds), once for every module
G0_MPS2 = 9.80665


def _somigliana(lat_deg):
    """(g(phi), sin^2 phi): normal gravity on the ellipsoid (eq. 4-1) and the latitude term."""
    s2 = np.sin(np.radians(lat_deg)) ** 2
    return GE_MPS2 * (1.0 + K * s2) / np.sqrt(1.0 - E2 * s2), s2


def _c1(s2):
    """The first-order height coefficient 2/a (1 + f + m - 2 f sin^2 phi), 1/m (eq. 4-3)."""
    return 2.0 / A_M * (1.0 + F + M - 2.0 * F * s2)


def gravity_mps2(lat_deg, h_m=0.0):
    """Normal gravity magnitude, m/s^2, at geodetic latitude ``lat_deg`` and height ``h_m``.

    g(phi, h) = g(phi) * [1 - 2/a (1 + f + m - 2 f sin^2 phi) h + 3 h^2 / a^2]
    """
    g0, s2 = _somigliana(lat_deg)
    return g0 * (1.0 - _c1(s2) * h_m + 3.0 * h_m * h_m / (A_M * A_M))


def gravity_gradient_per_s2(lat_deg, h_m=0.0):
    """d g / d h, 1/s^2 (negative: gravity falls with height)."""
    g0, s2 = _somigliana(lat_deg)
    return g0 * (-_c1(s2) + 6.0 * h_m / (A_M * A_M))


def gravity_coeffs(lat_deg: float, alt_offset_m: float = 0.0) -> tuple[float, float, float]:
    """(g0, c1, c2) with g(h) = g0 (1 - c1 h + c2 h^2), :func:`gravity_mps2`'s formula, for an
    altitude h measured from a datum alt_offset_m above sea level: g(h) = g_wgs84(h + offset).
    (What the compiled INS evaluates per step.)"""
    g0, s2 = _somigliana(lat_deg)
    c1 = _c1(s2)
    c2 = 3.0 / (A_M * A_M)
    if alt_offset_m:
        # expand g0 (1 - c1 (h + o) + c2 (h + o)^2) in powers of h
        o = float(alt_offset_m)
        k = 1.0 - c1 * o + c2 * o * o
        g0, c1, c2 = g0 * k, (c1 - 2.0 * c2 * o) / k, c2 / k
    return float(g0), float(c1), float(c2)


def effective_radius_m(lat_deg, h_m=0.0):
    """R such that dg/dh = -2 g / R: the radius in the paper's Delta-h formula."""
    return -2.0 * gravity_mps2(lat_deg, h_m) / gravity_gradient_per_s2(lat_deg, h_m)


def free_inertial_error_m(delta_a_mps2, t_s, lat_deg=45.0, h_m=0.0):
    """Closed-form altitude error of the free vertical channel under a constant specific-force
    error: Delta h(t) = dA R / (2 g) (cosh(t sqrt(2 g / R)) - 1)  (docs/design.md's erratum)."""
    g = gravity_mps2(lat_deg, h_m)
    r = effective_radius_m(lat_deg, h_m)
    return delta_a_mps2 * r / (2.0 * g) * (np.cosh(np.asarray(t_s) * np.sqrt(2.0 * g / r)) - 1.0)
