"""The equation of state, in one place: Tait's equation as the kernels compute it (a ti.func)
and its numpy twins for the host (output frames, the initial state, the cavitation floor).

    p = B ((rho / rho0)^gamma - 1),   B = c0^2 rho0 / gamma        (docs/physics.md Eq. 3.1)

Inverted for the density at a given pressure, rho = rho0 (1 + p / B)^(1 / gamma), it gives the
hydrostatic start (p = rho0 g (H - z), Eq. 3.2) and the density of the cavitation floor
(p = fluid.min_pressure, Eq. 10.1).
"""


import numpy as np
import taichi as ti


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


def hydrostatic_density(scene, height: np.ndarray) -> np.ndarray:
    """Densities for p = rho0 g (H - z), H the still surface, so that a still tank starts in
    equilibrium (§3)."""
    f = scene.fluid
    return density_np(f.rho0 * f.gravity * (scene.water_surface - height), f.rho0, scene.c0, f.gamma)


def min_density(scene) -> float:
    """The density of the cavitation floor, where Tait gives fluid.min_pressure (§10.1); 0
    without a floor."""
    f = scene.fluid
    if f.min_pressure is None:
        return 0.0
    return float(density_np(f.min_pressure, f.rho0, scene.c0, f.gamma))
