"""The gas piston (Bagnold 1939): a water column of length K moving at V towards a closed end
across an air layer of thickness D, gravity off, the column's back at the atmosphere's
pressure p0. The column is taken rigid (its acoustic time K / c_w is far below the
compression's), the air adiabatic and uniform (D / c_air likewise). With x the layer's
thickness (docs/physics.md §15):

    rho_w K x'' = p0 ((D / x)^gamma - 1),   x(0) = D,   x'(0) = -V                   (Eq. 15.1)

Its energy integral gives the peak pressure P = p_max / p0 (absolute) from the impact number
S = rho_w K V^2 / (p0 D) alone:

    S / 2 = (P^((gamma - 1) / gamma) - 1) / (gamma - 1) - 1 + P^(-1 / gamma)           (Eq. 15.2)

(S = 1 gives P = 3.57, S = 3 gives 9.84), and the time to the peak is the time x takes to
stop, from integrating Eq. 15.1. numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class GasPiston:
    """The theory's answer: the impact number, the peak (absolute ratio and gauge Pa) and its time."""
    impact_number: float
    peak_ratio: float
    peak_gauge_pa: float
    peak_time_s: float


def impact_number(rho_w: float, column: float, speed: float, p0: float, layer: float) -> float:
    """S = rho_w K V^2 / (p0 D)."""
    return rho_w * column * speed ** 2 / (p0 * layer)


def energy_balance(ratio: float, gamma: float) -> float:
    """The right-hand side of Eq. 15.2 at P = ratio: the air's work over p0 D, less the atmosphere's."""
    return (ratio ** ((gamma - 1) / gamma) - 1) / (gamma - 1) - 1 + ratio ** (-1 / gamma)


def peak_ratio(s: float, gamma: float = 1.4) -> float:
    """P solving Eq. 15.2 for impact number s (bisection: the balance rises with P from 0 at P = 1)."""
    if not s > 0:
        raise ValueError(f"impact number S = {s!r}: expected a positive number")
    lo, hi = 1.0, 2.0
    while energy_balance(hi, gamma) < s / 2:
        lo, hi = hi, 2 * hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if energy_balance(mid, gamma) < s / 2:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def peak_time(rho_w: float, column: float, speed: float, p0: float, layer: float, gamma: float = 1.4,
              steps: int = 20000) -> float:
    """The time from the start to the peak: Eq. 15.1 integrated (RK4 in the dimensionless time
    tau = t V / D) until the layer stops closing, the crossing found by linear interpolation."""
    s = impact_number(rho_w, column, speed, p0, layer)
    # y = x / D, w = y' (tau = t V / D): y'' = ((1 / y)^gamma - 1) / S, y(0) = 1, y'(0) = -1
    p_ratio = peak_ratio(s, gamma)
    y_min = p_ratio ** (-1 / gamma)
    # a step size that resolves the stop: the closing takes about (1 - y_min) of tau at most a few times over
    dtau = max(1 - y_min, 1e-6) * 20.0 / steps

    def rate(y: float, w: float) -> tuple[float, float]:
        return w, ((1 / y) ** gamma - 1) / s

    y, w, tau = 1.0, -1.0, 0.0
    for _ in range(50 * steps):
        k1 = rate(y, w)
        k2 = rate(y + 0.5 * dtau * k1[0], w + 0.5 * dtau * k1[1])
        k3 = rate(y + 0.5 * dtau * k2[0], w + 0.5 * dtau * k2[1])
        k4 = rate(y + dtau * k3[0], w + dtau * k3[1])
        y1 = y + dtau / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        w1 = w + dtau / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        if w1 >= 0.0:  # the layer stopped closing within this step
            tau += dtau * (-w) / (w1 - w)
            return tau * layer / speed
        y, w, tau = y1, w1, tau + dtau
    raise RuntimeError(f"gas piston: the layer did not stop within tau = {tau:g} (S = {s:g})")


def theory(rho_w: float, column: float, speed: float, p0: float, layer: float, gamma: float = 1.4) -> GasPiston:
    """The peak air pressure and its time for column K = `column` at V = `speed` over layer D = `layer`."""
    for name, value in (("rho_w", rho_w), ("column", column), ("speed", speed), ("p0", p0), ("layer", layer)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"gas piston: {name} = {value!r}: expected a positive number")
    s = impact_number(rho_w, column, speed, p0, layer)
    ratio = peak_ratio(s, gamma)
    return GasPiston(impact_number=s, peak_ratio=ratio, peak_gauge_pa=(ratio - 1) * p0,
                     peak_time_s=peak_time(rho_w, column, speed, p0, layer, gamma))
