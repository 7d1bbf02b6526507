"""The shock a piston drives into bubbly water (docs/physics.md §16.1): the one-dimensional
answer for the pressure at the centre of a plate meeting aerated water, before the relief from
its edges arrives, as rho0 c0 V (1 + 2V/c0) is for single-phase water (§12.3).

A piston at speed V into the mixture at rest at rho_m0 and p0 drives a shock of speed U; mass
and momentum across it give (Rankine-Hugoniot)

    rho_m0 U = rho_1 (U - V),   p_1 - p0 = rho_m0 U V
    =>  (p_1 - p0) (1 - rho_m0 / rho_1) = rho_m0 V^2                                (Eq. 16.4)

with rho_1 = rho(p_1) the mixture's density behind the shock, Eq. 16.1 (the bubbles at the
polytropic law, no heat exchanged within the shock). For a dilute mixture with a stiff liquid
and isothermal bubbles 1 - rho_m0 / rho_1 = alpha0 (1 - p0 / p_1), so that q = p_1 - p0 solves
q^2 = K (q + p0), K = rho_m0 V^2 / alpha0: the strong-shock limit q -> rho_m0 V^2 / alpha0.
numpy only (sph/mixture.py's closed form).
"""

from __future__ import annotations

from taichi_sph.sph import mixture


def shock_pressure(velocity: float, alpha0: float, rho_l0: float, c0: float, rho_g0: float, p0: float,
                   k: float) -> float:
    """p_1 - p0 (gauge, Pa) of Eq. 16.4 behind the shock a piston at `velocity` (m/s) drives into
    the mixture of Eq. 16.1 (arguments as mixture.density_np), by bisection on the gauge pressure."""
    if velocity <= 0:
        raise ValueError(f"velocity = {velocity!r}: expected a piston moving into the water (> 0 m/s)")
    rho_m0 = mixture.reference_density(alpha0, rho_l0, rho_g0)

    def excess(q: float) -> float:  # Eq. 16.4's left side less its right; increasing in q
        return q * (1.0 - rho_m0 / float(mixture.density_np(q, alpha0, rho_l0, c0, rho_g0, p0, k))) \
            - rho_m0 * velocity ** 2

    low, high = 1e-6, 1.0
    while excess(high) < 0:
        high *= 2.0
        if high > mixture.HIGHEST_PRESSURE:
            raise ValueError(f"no shock pressure below {mixture.HIGHEST_PRESSURE:g} Pa at V = {velocity:g} m/s")
    for _ in range(200):
        mid = 0.5 * (low + high)
        if excess(mid) < 0:
            low = mid
        else:
            high = mid
        if high - low <= 1e-10 * high:
            break
    return 0.5 * (low + high)
