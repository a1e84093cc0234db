"""Case-by-case reference: adaptive ``scipy.integrate.quad`` and ``scipy.optimize.brentq``.

Written straight from the paper's theta form (no substitution, no half-angle identities, no shared
code with :mod:`terramech.equations`), so it is an independent check of the fast path and the
baseline of :mod:`terramech.bench`. Scalars only, slow by design.
"""
from __future__ import annotations

import math
import sys

from scipy.integrate import quad
from scipy.optimize import brentq

__all__ = ["reference_forces", "reference_solve_load"]


def _moduli(soil, b: float, n: float) -> float:
    if soil.form == "bekker":
        return soil.kc / b + soil.kphi  # Bekker 1956: p = (kc / b + kphi) z^n
    return (soil.k1 + soil.k2 * b) / b**n  # Reece 1965: p = (k1 + k2 b)(z / b)^n


def reference_forces(theta1: float, slip: float, theta2: float, soil, radius_m: float, width_m: float,
                     epsrel: float = 1e-10) -> tuple[float, float, float]:
    """W (N), DP (N), T (N m) of a scalar case by adaptive quadrature split at theta_m."""
    r, b = float(radius_m), float(width_m)
    n = soil.n0 + soil.n1 * slip  # slip-sinkage n = n0 + n1 s
    k = _moduli(soil, b, n)
    theta_m = (soil.c1 + soil.c2 * slip) * theta1  # Wong & Reece 1967
    tan_phi = math.tan(soil.phi_rad)

    def sigma(t: float) -> float:
        if t >= theta_m:
            t_eq = t
        else:  # Wong & Reece 1967 rear region
            t_eq = theta1 - (t + theta2) / (theta_m + theta2) * (theta1 - theta_m)
        return k * (r * max(math.cos(t_eq) - math.cos(theta1), 0.0)) ** n

    def tau(t: float) -> float:
        j = r * ((theta1 - t) - (1.0 - slip) * (math.sin(theta1) - math.sin(t)))  # Wong & Reece 1967
        return (soil.c + sigma(t) * tan_phi) * (1.0 - math.exp(-j / soil.K))  # Janosi & Hanamoto 1961

    def integral(g) -> float:
        total = 0.0
        for lo, hi in ((-theta2, theta_m), (theta_m, theta1)):
            if hi > lo:
                total += quad(g, lo, hi, epsabs=1e-12, epsrel=epsrel, limit=200)[0]
        return total

    load = r * b * integral(lambda t: sigma(t) * math.cos(t) + tau(t) * math.sin(t))
    pull = r * b * integral(lambda t: tau(t) * math.cos(t) - sigma(t) * math.sin(t))
    torque = r * r * b * integral(tau)
    return load, pull, torque


def reference_solve_load(load_n: float, slip: float, theta2: float, soil, radius_m: float, width_m: float,
                         xtol: float = 1e-13) -> float:
    """theta1 (rad) carrying ``load_n`` by brentq on the reference W; NaN past theta1 = pi/2."""
    def residual(theta1: float) -> float:
        return reference_forces(theta1, slip, theta2, soil, radius_m, width_m)[0] - load_n

    upper = math.pi / 2
    if residual(upper) < 0.0:
        return math.nan
    return brentq(residual, 1e-9, upper, xtol=xtol, rtol=4 * sys.float_info.epsilon)
