"""The air cushion under a flat plate, lumped (docs/physics.md §17): the air between a plate of
width L, driven down at V, and the water below it, as one uniform pocket that escapes past the
plate's edges, and the water's surface under the plate as one moving piston. Per unit area of
the plate, with h the gap, w the surface's downward speed, m the pocket's air mass:

    h' = w - V                                                                   (Eq. 17.1)
    p = p0 (rho / rho_a)^gamma,   rho = m / h,   q = p - p0                       (Eq. 17.2)
    m' = -(e / L) G(p) h           (isentropic nozzle flux G, choked above 1.893 p0)   (Eq. 17.3)
    w = w_a(q) + w_m,   M w_m' = q,   M = k rho_m0 L                              (Eq. 17.4)

For the 2D strip (per unit span) e = 2 edges and k = pi / 8, a flat plate's added mass on a
free surface; for a square plate of side L (the experiment's), e = 4 and k = 4 / (3 pi^(3/2)),
half of Lamb's (8/3) rho R^3 for the disk of the same area (R = L / sqrt(pi)).

Eq. 17.4 is the water's response to the pocket's pressure: the acoustic (shock) branch w_a,
the speed behind the one-dimensional shock a pressure q drives into the water or the bubbly
mixture (Eq. 16.4 read the other way: w_a = sqrt(q (1 - rho_m0 / rho(q)) / rho_m0), q / (rho0
c0) in pure water), in parallel with the incompressible branch, the added mass of a flat plate
on a free surface (k above). The first holds while the relief from the
plate's edges has not arrived, the second after it; where one is small the other carries the
motion. Every constant is the scene's physical one: nothing here is fitted to the experiment.

The pocket's pressure rises as the gap closes and the air is pushed out (Verhagen 1967); it
slows the plate's approach to the water and pushes the water down before any contact, so the
water never meets the plate at V. With no escape and the acoustic branch off, the system is
the gas piston of §15.4 (Eq. 15.1) with M = rho K: tests/test_cushion.py checks it against
Eq. 15.2. numpy only; a case takes well under a second.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from taichi_sph.sph import mixture

# shape: (edges the pocket escapes by, per L; M / (rho_m0 L), the plate's added mass on a free surface)
SHAPES = {
    "strip": (2.0, math.pi / 8.0),  # 2D, per unit span (von Karman 1929)
    "square": (4.0, 4.0 / (3.0 * math.pi ** 1.5)),  # side L: half the equal-area disk's (8/3) rho R^3 (Lamb)
}
STEP_FRACTION = 0.05  # the time step over the fastest rate of Eq. 17.1-17.4 (RK4)
STEPS_TO_CONTACT = 2000  # at least this many steps over h0 / V and the water's time M / (rho_m0 c_m0)
FALL_FRACTION = 0.05  # the solution stops once the pressure has fallen below this part of its peak


@dataclass(frozen=True)
class Cushion:
    """The constants of Eq. 17.1-17.4 (SI units, gauge pressures over p0)."""

    width: float  # L, the plate's width (m; a square plate's side)
    velocity: float  # V, its constant downward speed (m/s)
    gap: float  # h0, the starting gap between the plate's bottom and the still surface (m)
    rho_l: float = 1000.0  # the liquid's density (kg/m^3)
    c0: float = 1480.0  # the liquid's sound speed (m/s)
    aeration: float = 0.0  # alpha0, the water's void fraction at p0 (a bubbly mixture, Eq. 16.1)
    polytropic_k: float = 1.0  # the bubbles' polytropic exponent
    rho_a: float = 1.2  # the air's density at p0 (kg/m^3)
    p0: float = 101325.0  # the atmosphere (Pa)
    gamma: float = 1.4  # the cushion's adiabatic exponent
    escape: bool = True  # False: no air leaves the pocket (the gas piston)
    acoustic: bool = True  # False: no acoustic branch in Eq. 17.4 (the gas piston's rigid column)
    water_mass: float | None = None  # M (kg/m^2); None: the shape's k rho_m0 L
    shape: str = "strip"  # "strip" (2D) or "square" (SHAPES)

    def __post_init__(self):
        for name in ("width", "velocity", "gap", "rho_l", "c0", "rho_a", "p0"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"cushion {name} = {value!r}: expected a positive number")
        if not 0.0 <= self.aeration < 0.2:
            raise ValueError(f"cushion aeration = {self.aeration!r}: expected a void fraction in [0, 0.2)")
        if self.shape not in SHAPES:
            raise ValueError(f"cushion shape = {self.shape!r}: expected one of {', '.join(SHAPES)}")
        if not self.gamma > 1.0:
            raise ValueError(f"cushion gamma = {self.gamma!r}: expected an adiabatic exponent above 1")

    @property
    def rho_m0(self) -> float:
        return mixture.reference_density(self.aeration, self.rho_l, self.rho_a)

    @property
    def mass(self) -> float:
        """M of Eq. 17.4 (kg/m^2)."""
        return self.water_mass if self.water_mass is not None else SHAPES[self.shape][1] * self.rho_m0 * self.width

    @property
    def edges_per_width(self) -> float:
        """e / L of Eq. 17.3 (1/m)."""
        return SHAPES[self.shape][0] / self.width

    @property
    def contact_time(self) -> float:
        """When the plate would reach the still surface with no air: h0 / V."""
        return self.gap / self.velocity


@dataclass(frozen=True)
class CushionPeak:
    """The solution's peak pocket pressure and the state at it, and the pressure's series."""

    peak_pa: float  # gauge
    peak_time_s: float  # from the start (the plate h0 above the surface)
    contact_time_s: float  # h0 / V
    gap_m: float  # h at the peak
    surface_speed: float  # w at the peak (m/s)
    air_left: float  # m / m(0) at the peak
    impulse_pa_s: float  # the seed's 1/2 P_max (dt_rise + dt_fall), bounds at a tenth of the peak
    time: np.ndarray
    pressure: np.ndarray  # gauge (Pa)


def _pocket_pressure(c: Cushion, h: float, m: float) -> float:
    """q of Eq. 17.2."""
    return c.p0 * ((m / h) / c.rho_a) ** c.gamma - c.p0


def _edge_flux(c: Cushion, q: float, h: float, m: float) -> float:
    """G of Eq. 17.3 (kg/(m^2 s)), positive out of the pocket: isentropic flow from the higher
    pressure, the pocket's or the atmosphere's, through the edge's gap to the other."""
    p = q + c.p0
    rho = m / h
    if p >= c.p0:
        up_p, up_rho, down, sign = p, rho, c.p0, 1.0
    else:
        up_p, up_rho, down, sign = c.p0, c.rho_a, p, -1.0
    g = c.gamma
    ratio = up_p / down
    if ratio >= ((g + 1.0) / 2.0) ** (g / (g - 1.0)):  # choked (1.893 at gamma = 1.4)
        return sign * up_rho * (2.0 / (g + 1.0)) ** (1.0 / (g - 1.0)) * math.sqrt(2.0 * g / (g + 1.0) * up_p / up_rho)
    speed = math.sqrt(max(0.0, 2.0 * g / (g - 1.0) * up_p / up_rho * (1.0 - ratio ** (-(g - 1.0) / g))))
    return sign * up_rho * ratio ** (-1.0 / g) * speed


def _acoustic_speed(c: Cushion, q: float) -> float:
    """w_a of Eq. 17.4: the water's speed behind the shock that a pressure q drives into it."""
    if not c.acoustic or q == 0.0:
        return 0.0
    rho = float(mixture.density_np(q, c.aeration, c.rho_l, c.c0, c.rho_a, c.p0, c.polytropic_k))
    return math.copysign(math.sqrt(abs(q * (1.0 - c.rho_m0 / rho)) / c.rho_m0), q)


def _rates(c: Cushion, y: np.ndarray) -> tuple[np.ndarray, float]:
    """(h', w_m', m') of Eq. 17.1-17.4 at y = (h, w_m, m), and q."""
    h, w_m, m = y
    q = _pocket_pressure(c, h, m)
    w = _acoustic_speed(c, q) + w_m
    flux = c.edges_per_width * _edge_flux(c, q, h, m) * h if c.escape else 0.0
    return np.array([w - c.velocity, q / c.mass, -flux]), q


def _fastest_rate(c: Cushion, y: np.ndarray, rates: np.ndarray, q: float, impedance: float) -> float:
    """An upper estimate of the system's fastest rate (1/s) at y, for the step."""
    h, _, m = y
    stiffness = c.gamma * (q + c.p0) / h  # -dq/dh
    rate = abs(rates[0]) / h + abs(rates[2]) / m + math.sqrt(stiffness / c.mass)
    if c.acoustic:
        rate += stiffness / impedance
    return rate


def solve(c: Cushion) -> CushionPeak:
    """Integrate Eq. 17.1-17.4 from rest (h0, the air at p0) past the pocket's peak pressure
    (RK4); the peak, the state at it and the pulse's impulse."""
    # the softest impedance of the water: the mixture's at p0 (it stiffens under pressure)
    impedance = c.rho_m0 * float(mixture.sound_speed_np(c.rho_m0, c.aeration, c.rho_l, c.c0, c.rho_a, c.p0,
                                                        c.polytropic_k))
    y = np.array([c.gap, 0.0, c.rho_a * c.gap])
    t, peak = 0.0, (0.0, 0.0, y.copy())
    longest = (c.contact_time + c.mass / impedance) / STEPS_TO_CONTACT  # the approach's and the water's times
    end = 4.0 * c.contact_time + 0.05
    times, pressures = [0.0], [0.0]
    while t < end:
        k1, q = _rates(c, y)
        dt = min(longest, STEP_FRACTION / _fastest_rate(c, y, k1, q, impedance))
        k2, _ = _rates(c, y + 0.5 * dt * k1)
        k3, _ = _rates(c, y + 0.5 * dt * k2)
        k4, _ = _rates(c, y + dt * k3)
        y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        t += dt
        if not (y[0] > 0.0 and y[2] > 0.0):
            raise ValueError(f"the cushion's gap or air vanished at t = {t:g} s (h = {y[0]:g} m, "
                             f"m = {y[2]:g} kg/m^2): the step did not resolve it")
        q = _pocket_pressure(c, y[0], y[2])
        times.append(t)
        pressures.append(q)
        if q > peak[0]:
            peak = (q, t, y.copy())
        elif q < FALL_FRACTION * peak[0]:
            break
    q_peak, t_peak, y_peak = peak
    time, pressure = np.array(times), np.array(pressures)
    return CushionPeak(peak_pa=q_peak, peak_time_s=t_peak, contact_time_s=c.contact_time, gap_m=float(y_peak[0]),
                       surface_speed=float(_acoustic_speed(c, q_peak) + y_peak[1]),
                       air_left=float(y_peak[2] / (c.rho_a * c.gap)),
                       impulse_pa_s=_impulse(time, pressure), time=time, pressure=pressure)


def _impulse(time: np.ndarray, pressure: np.ndarray) -> float:
    """The seed's impulse of the main pulse (analysis.series.pressure_impulse)."""
    from taichi_sph.analysis import series

    return float(series.pressure_impulse(time, pressure).seed)


def from_scene(scene, shape: str | None = None) -> Cushion:
    """The cushion of a plate scene: its plate, gap and speed, its water (the bubbly mixture's
    constants, or single-phase water at the scene's c0) and its air. shape: "strip" or "square";
    None: a 2D scene's strip, a 3D scene's square plate (plate.depth = plate.width)."""
    from taichi_sph.errors import UsageError

    plate = scene.plate
    if plate is None:
        raise UsageError(f"{scene.info.name}: the scene has no [plate]; the cushion is the air under a plate")
    if scene.info.dim == 3:
        if shape == "strip":
            raise UsageError("--shape strip: a 3D scene's plate is not a strip; expected --shape square")
        if plate.depth is not None and not math.isclose(plate.depth, plate.width):
            raise UsageError(f"plate.depth = {plate.depth!r}: the 3D cushion is a square plate; expected "
                             f"plate.depth = plate.width = {plate.width!r}")
        shape = "square"
    shape = shape or "strip"
    if shape not in SHAPES:
        raise UsageError(f"--shape {shape}: expected one of {', '.join(SHAPES)}")
    if plate.velocity_table:
        raise UsageError(f"plate.velocity_table = {plate.velocity_table!r}: the cushion takes a constant "
                         "plate.velocity; expected no table")
    if not plate.velocity > 0:
        raise UsageError(f"plate.velocity = {plate.velocity!r}: the cushion forms under a plate moving down; "
                         "expected a speed above 0 m/s")
    if not plate.gap > 0:
        raise UsageError(f"plate.gap = {plate.gap!r}: the cushion forms as the plate closes on the water; "
                         "expected a gap above the surface (> 0 m, e.g. --set plate.gap=0.02)")
    f = scene.fluid
    air = scene.air
    bubbly = f.mixture == "bubbly"
    if f.aeration > 0 and not bubbly and not isinstance(f.c0, str):
        raise UsageError(f"fluid.aeration = {f.aeration!r}: this water (fluid.mixture = {f.mixture!r}, fluid.c0 = "
                         f"{f.c0!r} m/s) does not read the aeration, so its cushion would be the pure water's; "
                         "expected fluid.mixture = \"bubbly\" (with fluid.c0 = 1480, plate2d_air's water, the "
                         "model of the 2D matrix) or fluid.c0 = \"brennen\"")
    return Cushion(width=plate.width, velocity=plate.velocity, gap=plate.gap, rho_l=f.rho0, c0=scene.c0,
                   aeration=f.aeration if bubbly else 0.0, polytropic_k=f.polytropic_k,
                   rho_a=air.rho0 if air is not None else f.gas_density,
                   p0=air.pressure if air is not None else f.atmosphere,
                   gamma=air.gamma if air is not None else 1.4, shape=shape)
