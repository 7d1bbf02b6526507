"""Aerated water as a bubbly mixture whose air compresses with the pressure (fluid.mixture =
"bubbly"; docs/physics.md §16), so that no sound speed is fitted: the liquid keeps Tait's
equation at its own sound speed (fluid.c0, water's 1480 m/s) and the bubbles, a fixed mass
fraction x of the mixture, follow the polytropic law at the atmosphere's pressure p0:

    1 / rho = (1 - x) / rho_l(P) + x / rho_g(P)                                        (Eq. 16.1)
    rho_l(P) = rho_l0 (1 + (P - p0) / B)^(1/7),   B = rho_l0 c0^2 / 7   (Tait, Eq. 3.1)
    rho_g(P) = rho_g0 (P / p0)^(1/k)                                    (k = fluid.polytropic_k)
    x = alpha0 rho_g0 / rho_m0,   rho_m0 = (1 - alpha0) rho_l0 + alpha0 rho_g0          (Eq. 16.2)

with P the absolute pressure, alpha0 = fluid.aeration the void fraction at p0, and the gauge
pressure P - p0 what the solver carries. The density follows from the pressure in closed form;
the kernels need the inverse, read from a table of Eq. 16.1 on a logarithmic grid of P (binary
search, then linear interpolation in rho: a relative error below 1e-5 in P). At alpha0 = 0 the
mixture is Tait's water. Its sound speed at p0 is Wood's, 1 / (rho c^2) = (1 - alpha) / (rho_l
c_l^2) + alpha / (k p0) (about Brennen's 114 m/s at 0.78 %), rising towards the liquid's as the
bubbles close. Its local sound speed, c(rho) = sqrt(dP/drho) along Eq. 16.1 (Eq. 16.3), is what a
Riemann wall (§10.4) uses for the mixture's impedance rho c.
"""

import math

import numpy as np
import taichi as ti

TABLE_SIZE = 8192
LOWEST_PRESSURE = 100.0  # Pa absolute: the table's bottom (the cavitation floor lies above it)
HIGHEST_PRESSURE = 1.0e9  # Pa absolute: far above any impact of the scenes (the health check stops at ~5 rho c V)


def gas_mass_fraction(alpha0: float, rho_l0: float, rho_g0: float) -> float:
    """x of Eq. 16.2."""
    return alpha0 * rho_g0 / ((1.0 - alpha0) * rho_l0 + alpha0 * rho_g0)


def reference_density(alpha0: float, rho_l0: float, rho_g0: float) -> float:
    """rho_m0, the mixture's density at p0."""
    return (1.0 - alpha0) * rho_l0 + alpha0 * rho_g0


def density_np(gauge, alpha0: float, rho_l0: float, c0: float, rho_g0: float, p0: float, k: float):
    """The mixture's density at gauge pressure `gauge` (Eq. 16.1), float64."""
    pressure = p0 + np.asarray(gauge, dtype=float)
    x = gas_mass_fraction(alpha0, rho_l0, rho_g0)
    b = rho_l0 * c0 ** 2 / 7.0
    rho_l = rho_l0 * np.maximum(1.0 + (pressure - p0) / b, 1e-12) ** (1.0 / 7.0)
    volume = (1.0 - x) / rho_l
    if x > 0:
        volume = volume + x / (rho_g0 * np.maximum(pressure / p0, 1e-12) ** (1.0 / k))
    return 1.0 / volume


def table_np(alpha0: float, rho_l0: float, c0: float, rho_g0: float, p0: float, k: float):
    """(density, gauge pressure) at TABLE_SIZE absolute pressures log-spaced over
    [LOWEST_PRESSURE, HIGHEST_PRESSURE]; the density increases along it."""
    pressure = np.geomspace(LOWEST_PRESSURE, HIGHEST_PRESSURE, TABLE_SIZE)
    return density_np(pressure - p0, alpha0, rho_l0, c0, rho_g0, p0, k), pressure - p0


def pressure_np(rho, alpha0: float, rho_l0: float, c0: float, rho_g0: float, p0: float, k: float):
    """The gauge pressure at density rho: the table's inverse, as the kernels read it
    (numpy twin of BubblyWater.pressure), clamped to the table's ends."""
    density, gauge = table_np(alpha0, rho_l0, c0, rho_g0, p0, k)
    return np.interp(np.asarray(rho, dtype=float), density, gauge)


def sound_speed_np(rho, alpha0: float, rho_l0: float, c0: float, rho_g0: float, p0: float, k: float):
    """numpy twin of BubblyWater.sound_speed: sqrt(dP/drho) of the table's interval holding rho
    (Eq. 16.3)."""
    density, gauge = table_np(alpha0, rho_l0, c0, rho_g0, p0, k)
    lo = np.clip(np.searchsorted(density, np.asarray(rho, dtype=float), side="right") - 1, 0, TABLE_SIZE - 2)
    return np.sqrt((gauge[lo + 1] - gauge[lo]) / (density[lo + 1] - density[lo]))


def wood_sound_speed(alpha0: float, rho_l0: float, c0: float, rho_g0: float, p0: float, k: float) -> float:
    """The mixture's sound speed at p0 (Wood's equation)."""
    rho = reference_density(alpha0, rho_l0, rho_g0)
    compliance = (1.0 - alpha0) / (rho_l0 * c0 ** 2) + (alpha0 / (k * p0) if alpha0 > 0 else 0.0)
    return 1.0 / math.sqrt(rho * compliance)


@ti.data_oriented
class BubblyWater:
    """The table of Eq. 16.1 in fields, and its inverse as a ti.func."""

    def __init__(self, alpha0: float, rho_l0: float, c0: float, rho_g0: float, p0: float, k: float, real):
        density, gauge = table_np(alpha0, rho_l0, c0, rho_g0, p0, k)
        np_real = np.float32 if real == ti.f32 else np.float64
        self.density = ti.field(real, TABLE_SIZE)
        self.gauge = ti.field(real, TABLE_SIZE)
        self.density.from_numpy(density.astype(np_real))
        self.gauge.from_numpy(gauge.astype(np_real))

    @ti.func
    def interval(self, rho):
        """lo with density[lo] <= rho < density[lo + 1], by bisection (rho inside the table)."""
        lo, hi = 0, TABLE_SIZE - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if self.density[mid] <= rho:
                lo = mid
            else:
                hi = mid
        return lo

    @ti.func
    def pressure(self, rho):
        """Gauge pressure at density rho (Eq. 16.1 inverted): the table's interval by bisection,
        then linear interpolation; clamped at the table's ends."""
        p = 0.0
        if rho <= self.density[0]:
            p = self.gauge[0]
        elif rho >= self.density[TABLE_SIZE - 1]:
            p = self.gauge[TABLE_SIZE - 1]
        else:
            lo = self.interval(rho)
            w = (rho - self.density[lo]) / (self.density[lo + 1] - self.density[lo])
            p = self.gauge[lo] + w * (self.gauge[lo + 1] - self.gauge[lo])  # Eq. 16.1 inverted
        return p

    @ti.func
    def sound_speed(self, rho):
        """The mixture's local sound speed sqrt(dP/drho) at density rho (Eq. 16.3): the slope of
        the table's interval holding rho (its end intervals outside it)."""
        lo = 0
        if rho >= self.density[TABLE_SIZE - 1]:
            lo = TABLE_SIZE - 2
        elif rho > self.density[0]:
            lo = self.interval(rho)
        return ti.sqrt((self.gauge[lo + 1] - self.gauge[lo]) / (self.density[lo + 1] - self.density[lo]))
