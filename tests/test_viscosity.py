"""The Morris viscous term against the analytic decay of a Stokes eigenmode of the tank.

The set-up is chosen so that every boundary the solver has is exact for the mode, and the
only physics left is the viscous term:

    tank L x H (L = 2H), no plate, gravity 0 (uniform density rho0, pressure 0), at rest
    except for the cellular flow of stream function psi = U (H / pi) sin(pi z / H) sin(pi x / L):

        u_x =  U          cos(pi z / H) sin(pi x / L)
        u_z = -U (H / L)  sin(pi z / H) cos(pi x / L)

* it is divergence free, so continuity leaves the density (and the pressure) at rest;
* the mirror ghosts copy the tangential velocity and negate the normal one. About the
  floor z = 0, u_x is even and u_z odd; about the walls x = 0 and x = L, u_x is odd and u_z
  even (and at the corners both are odd about both): the ghosts carry the mode's own
  mirror image, so the free-slip walls and floor are exactly what the mode satisfies;
* at the free surface z = H, u_z = 0 (the surface stays flat) and the shear stress
  du_x/dz + du_z/dx vanishes (the surface is stress free);
* psi is an eigenfunction of the Laplacian, so u . grad u is a pure gradient (as for the
  Taylor-Green vortex) and the pressure it needs is of order rho U^2, 0.1 Pa here: the mode
  is an exact Navier-Stokes solution, which decays as exp(-nu K^2 t),
  K^2 = pi^2 (1/H^2 + 1/L^2), nu = viscosity / rho0.

The test sets this velocity with Simulation.set_state, steps the real solver until the
analytic amplitude has fallen to 60 % (exp(-0.5)), projects the particles' velocities on the
mode at ten times and fits the decay rate of the amplitude. SPH differs from the continuum
at the free surface, where the kernel is cut off and the Morris sum misses the neighbours
above; that error shrinks with dx / H (a few per cent at H / dx = 20). The fitted rate must
match nu K^2 within RATE_TOLERANCE. A viscous term of the wrong sign is anti-diffusion (the
mode grows and the particle-scale noise explodes), a dropped term leaves the mode undamped;
both fail by far more than the tolerance.

Numbers: viscosity 4 Pa s (nu = 4e-3 m^2/s) over H = 0.2 m gives nu K^2 = 1.2 /s, so the
run is 0.4 s; Re = U L / nu = 1 at U = 0.01 m/s, so the flow is viscous and linear. c0 = 2 m/s
is 200 times U (density changes of order (U / c0)^2) and gives dt = 0.2 h / c0 = 1.5 ms,
below the explicit viscous limit 0.125 h^2 / nu = 7 ms. h = 1.5 dx, as the still tank, where
the lattice's kernel moments are closest to the continuum's.
"""

import math

import numpy as np
import pytest

from taichi_sph.config import scene
from taichi_sph.sph.solver import Simulation

DEPTH, LENGTH, DX = 0.2, 0.4, 0.01
VISCOSITY = 4.0  # Pa s, dynamic
SPEED = 0.01  # m/s, the mode's amplitude U
DECAY = 0.5  # run until the analytic amplitude is exp(-DECAY)
SAMPLES = 10
RATE_TOLERANCE = 0.06  # relative, on the fitted decay rate


def shear_tank():
    return scene.from_dict(dict(
        scene=dict(name="viscous_mode", description="a decaying Stokes mode in a still tank without gravity"),
        tank=dict(length=LENGTH, water_depth=DEPTH, height=2 * DEPTH),
        resolution=dict(dx=DX, h_over_dx=1.5),
        fluid=dict(c0=2.0, viscosity=VISCOSITY, gravity=0.0),
        time=dict(end=1.0)))


def mode(position):
    """The mode's velocity per unit U at the given (n, 2) positions."""
    kx, kz = math.pi / LENGTH, math.pi / DEPTH
    x, z = position[:, 0], position[:, 1]
    return np.stack([np.cos(kz * z) * np.sin(kx * x), -(DEPTH / LENGTH) * np.sin(kz * z) * np.cos(kx * x)], axis=1)


def amplitude(sim):
    """Least-squares amplitude of the mode in the particles' velocities (m/s)."""
    state = sim.state()
    shape = mode(state["position"].astype(float))
    return float((state["velocity"].astype(float) * shape).sum() / (shape * shape).sum())


@pytest.mark.parametrize("schedule", [pytest.param("striped", marks=pytest.mark.quick), "full"])
def test_viscous_mode_decays_at_the_analytic_rate(cpu, schedule):
    s = shear_tank()
    rate = s.fluid.viscosity / s.fluid.rho0 * math.pi ** 2 * (1 / DEPTH ** 2 + 1 / LENGTH ** 2)
    end = DECAY / rate
    sim = Simulation(s, schedule=schedule)
    state = sim.state()
    state["velocity"] = (SPEED * mode(state["position"])).astype(state["velocity"].dtype)
    sim.set_state(**state, time=0.0, step=0)
    assert amplitude(sim) == pytest.approx(SPEED, rel=1e-4)  # the projection reads the mode back

    times, amplitudes = [0.0], [SPEED]
    for k in range(1, SAMPLES + 1):
        while sim.time < k * end / SAMPLES:
            sim.step()
            if sim.probe_rows == sim.probes.chunk:
                sim.take_probe_rows()  # no probes, but the buffer must be emptied
        times.append(sim.time)
        amplitudes.append(amplitude(sim))
    times, amplitudes = np.array(times), np.array(amplitudes)
    assert np.all(amplitudes > 0), amplitudes

    slope, _ = np.polyfit(times, np.log(amplitudes / SPEED), 1)
    assert -slope == pytest.approx(rate, rel=RATE_TOLERANCE)
    # an exponential all the way, not a rate that is right only on average
    np.testing.assert_allclose(amplitudes / SPEED, np.exp(-rate * times), rtol=RATE_TOLERANCE * DECAY)
