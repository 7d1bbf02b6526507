"""delta-SPH density diffusion (fluid.delta_sph, Molteni & Colagrossi 2009), off in the seed.

The term is checked against a brute-force sum over a disturbed still tank, and on the plate
impact, where it damps the ringing after contact while the acoustic plateau holds. Fourtakas'
form (fluid.density_diffusion = "fourtakas", the accurate preset's) is checked on a still tank
in its hydrostatic state, where it must (nearly) vanish while Molteni's does not.
"""

import numpy as np
import pytest
from conftest import SCENES
from test_physics import run_probes

from taichi_sph.analysis import series
from taichi_sph.config import scene
from taichi_sph.sph.kernel import normalisation
from taichi_sph.sph.solver import Simulation

TANK = ["resolution.dx=0.05", "fluid.gravity=0"]  # uniform density: only the bump differs
DELTA = 0.1


def density_rates(overrides, bump_particle, bump):
    """Density rates of a still tank whose particle `bump_particle` is `bump` denser."""
    s = scene.load(SCENES / "hydrostatic2d.toml", TANK + overrides)
    sim = Simulation(s)
    state = sim.state()
    state["density"][bump_particle] *= 1.0 + bump
    sim.set_state(**state, time=0.0, step=0)
    sim.prepare_sorted()
    sim.run_pass("rates")
    return s, state, sim.particles.density_rate.to_numpy()


@pytest.mark.quick
def test_density_diffusion_matches_a_brute_force_sum(cpu):
    s0 = scene.load(SCENES / "hydrostatic2d.toml", TANK)
    pos = s0.fluid_lattice()
    middle = np.array([s0.tank.length / 2, s0.tank.water_depth / 2])
    bumped = int(np.argmin(np.linalg.norm(pos - middle, axis=1)))  # deep inside: no wall in reach
    _, state, plain = density_rates([], bumped, 0.01)
    s, _, diffused = density_rates([f"fluid.delta_sph={DELTA}"], bumped, 0.01)

    # 2 delta h c0 sum_j (rho_j - rho_i) (-F_ij) m / rho_j, F = -5 a_d (1 - q/2)^3 / h^2
    x, rho = state["position"], state["density"].astype(float)
    h, m = s.h, s.particle_mass
    r = np.linalg.norm(x - x[bumped], axis=1)
    near = (r < 2 * h) & (r > 0)
    minus_f = 5 * normalisation(2, h) * (1 - r[near] / (2 * h)) ** 3 / h ** 2
    expected = 2 * DELTA * h * s.c0 * np.sum((rho[near] - rho[bumped]) * minus_f * m / rho[near])
    assert expected < 0  # the denser particle loses density to its neighbours
    assert diffused[bumped] - plain[bumped] == pytest.approx(expected, rel=1e-3)
    # ... and its neighbours gain it: the term conserves mass (sum of V_i d rho_i / dt)
    gain = (diffused - plain) * m / rho
    assert np.all(gain[near] > 0)
    assert abs(gain.sum()) < 1e-3 * abs(gain[bumped])


def acoustic(overrides):
    s = scene.load(SCENES / "plate2d.toml", ["resolution.dx=0.04", "time.end=0.002", "time.cfl=0.2", *overrides])
    t, p = run_probes(Simulation(s), s.time.end)
    p2 = p[:, [pr.name for pr in s.probes].index("P2")]
    return series.acoustic_check(t, p2, s.fluid.rho0, s.c0, s.plate.velocity, s.plate.width / 2)


def test_density_diffusion_damps_the_ringing_and_keeps_the_plateau(cpu):
    plain = acoustic([])
    diffused = acoustic([f"fluid.delta_sph={DELTA}"])
    assert diffused.ratio == pytest.approx(1.0, abs=0.10)
    assert diffused.overshoot < plain.overshoot


def hydrostatic_diffusion(form):
    """The density rates of hydrostatic2d at rest in its hydrostatic initial state, delta-SPH
    of the given form on: at rest continuity is zero, so the rate is the diffusion alone."""
    s = scene.load(SCENES / "hydrostatic2d.toml", [f"fluid.delta_sph={DELTA}", f"fluid.density_diffusion={form}"])
    sim = Simulation(s)
    sim.prepare_sorted()
    sim.run_pass("rates")
    state = sim.state()
    return s, state, sim.particles.density_rate.to_numpy()[:len(state["position"])]


def test_fourtakas_diffusion_leaves_the_hydrostatic_state_alone(cpu):
    """Molteni's term diffuses the still tank's density gradient where the kernel is cut off
    (floor, walls, surface); Fourtakas' subtracts the gradient rho0 g / c0^2 from each fluid pair's
    density gap and skips ghosts, so only Tait's departure from a linear profile is left.

    Measured (2026-12-21, AMD EPYC, cpu f32, dx = 0.02): the largest Fourtakas rate is 1.58 % of
    the largest Molteni rate (bound: 3 %); it matches the brute-force sum below to 4.1e-5 of that
    scale (bound: 1e-3). With the correction's sign flipped (gap += G z_ij) the brute-force sum
    gives 1.87x Molteni's largest rate, and both bounds fail."""
    s, state, molteni = hydrostatic_diffusion("molteni")
    _, _, fourtakas = hydrostatic_diffusion("fourtakas")
    scale = np.abs(molteni).max()
    assert scale > 1.0  # kg/m^3/s: Molteni's term does act on the still tank

    # 2 delta h c0 sum_j (rho_j - rho_i - G (z_i - z_j)) (-F_ij) m / rho_j over fluid j only,
    # G = rho0 g / c0^2 (Fourtakas et al. 2019)
    x, rho = state["position"].astype(float), state["density"].astype(float)
    h, m = s.h, s.particle_mass
    gradient = s.fluid.rho0 * s.fluid.gravity / s.c0 ** 2
    expected = np.zeros(len(x))
    for i in range(len(x)):
        r = np.linalg.norm(x - x[i], axis=1)
        near = (r < 2 * h) & (r > 0)
        minus_f = 5 * normalisation(2, h) * (1 - r[near] / (2 * h)) ** 3 / h ** 2
        gap = rho[near] - rho[i] - gradient * (x[i, -1] - x[near, -1])
        expected[i] = 2 * DELTA * h * s.c0 * np.sum(gap * minus_f * m / rho[near])
    assert np.abs(fourtakas - expected).max() < 1e-3 * scale
    assert np.abs(fourtakas).max() < 0.03 * scale
