"""The equation of state, in one place: Tait's equation as the kernels compute it (a ti.func)
and its numpy twins for the host (output frames, the initial state, the cavitation floor).

    p = B ((rho / rho0)^gamma - 1),   B = c0^2 rho0 / gamma        (docs/physics.md Eq. 3.1)

Inverted for the density at a given pressure, rho = rho0 (1 + p / B)^(1 / gamma), it gives the
hydrostatic start (p = rho0 g (H - z), Eq. 3.2) and the density of the cavitation floor
(p = fluid.min_pressure, Eq. 10.1).
"""


import numpy as np
import taichi as ti

from taichi_sph.sph import mixture


def tait_b(rho0: float, c0: float, gamma: float) -> float:
    """Tait's stiffness B = c0^2 rho0 / gamma (Pa)."""
    return c0 ** 2 * rho0 / gamma


@ti.func
def pressure(rho, rho0: ti.template(), b, b_over_rho0, gamma: ti.template()):
    """Tait pressure (Pa, gauge) of density rho; rho0 and gamma are compile-time constants, B and
    B / rho0 values read at run time (sound_speed.SoundSpeedValues: they follow c0).

    B (r^7 - 1), r = rho / rho0, is evaluated as r^4 (rho B/rho0) r^2 - B: the order in which
    LLVM's fast-math reassociation evaluated it when B was a compile-time constant (it
    distributed B over the bracket and folded it into 1/rho0), kept so that the float32 results
    stay what they were to the bit (tests/test_reference_series.py). B/rho0 is that folded
    constant, rounded as the compiler rounded it (sound_speed.sound_speed_values). Other
    exponents take B distributed over the bracket alike, r^gamma B - B."""
    ratio = rho / rho0
    p = 0.0
    if ti.static(gamma == 7.0):  # the usual exponent: multiplications, no pow
        r2 = ratio * ratio
        p = r2 * r2 * (rho * b_over_rho0) * r2 - b  # Eq. 3.1
    else:
        p = ti.pow(ratio, gamma) * b - b  # Eq. 3.1
    return p


def pressure_np(rho, rho0: float, c0: float, gamma: float):
    """numpy twin of `pressure` (float64 on the host)."""
    return c0 ** 2 * rho0 / gamma * ((rho / rho0) ** gamma - 1.0)  # Eq. 3.1


def density_np(p, rho0: float, c0: float, gamma: float):
    """The density at which Tait gives pressure p (Eq. 3.1 inverted); 0 below the pressure
    -B, where Tait has no density."""
    ratio = 1.0 + p * gamma / (rho0 * c0 ** 2)
    return rho0 * np.maximum(ratio, 0.0) ** (1.0 / gamma)


def is_bubbly(scene) -> bool:
    """Does the scene's water follow the bubbly mixture (mixture.py) rather than Tait at c0?"""
    return scene.fluid.mixture == "bubbly" and scene.fluid.aeration > 0


def mixture_args(scene) -> tuple[float, ...]:
    """(alpha0, rho_l0, c0, rho_g0, p0, k) of the scene's bubbly mixture (mixture.py)."""
    f = scene.fluid
    return f.aeration, f.rho0, scene.c0, f.gas_density, f.atmosphere, f.polytropic_k


def water_density_np(scene, p):
    """The water's density at gauge pressure p: Tait inverted, or the bubbly mixture's (Eq. 16.1)."""
    f = scene.fluid
    if is_bubbly(scene):
        return mixture.density_np(p, *mixture_args(scene))
    return density_np(p, f.rho0, scene.c0, f.gamma)


def water_pressure_np(scene, rho):
    """The water's gauge pressure at density rho (numpy twin of FluidModel.pressure)."""
    f = scene.fluid
    if is_bubbly(scene):
        return mixture.pressure_np(rho, *mixture_args(scene))
    return pressure_np(rho, f.rho0, scene.c0, f.gamma)


def hydrostatic_density(scene, height: np.ndarray) -> np.ndarray:
    """Densities for p = rho g (H - z), H the still surface, so that a still tank starts in
    equilibrium (§3); rho is rho0, or the bubbly mixture's rho_m0."""
    f = scene.fluid
    if is_bubbly(scene):
        rho_m0 = mixture.reference_density(f.aeration, f.rho0, f.gas_density)
        return water_density_np(scene, rho_m0 * f.gravity * (scene.water_surface - height))
    return density_np(f.rho0 * f.gravity * (scene.water_surface - height), f.rho0, scene.c0, f.gamma)


def min_density(scene) -> float:
    """The density of the cavitation floor, where Tait gives fluid.min_pressure (§10.1); 0
    without a floor."""
    f = scene.fluid
    if f.min_pressure is None:
        return 0.0
    return float(water_density_np(scene, f.min_pressure))
