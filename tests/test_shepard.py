"""The Shepard density filter (docs/physics.md Eq. 6.1) against a brute-force sum:

    rho_i <- sum_j m W_ij / sum_j (m / rho_j) W_ij,   j over i itself and its neighbours

The still tank is given a density field that the filter must change: a little noise on every
particle and one particle 1 % denser, deep inside. The filter alone is run on it
(run_pass("shepard")), with both pair schedules, and every fluid particle's result, walls and
free surface included, is compared with the sum over the fluid and ghost particles that the
solver itself sorted (position_s, density_s, tag_s: the ghosts are where the boundary put
them, with their source's density). The tank has no plate, so every particle within the
support 2h is visible.

The self term matters most where a particle's density differs from its neighbours': with it
the bumped particle keeps a share W(0) / sum_j W_ij (about a quarter at h = 1.5 dx) of its
excess, without it none, and a filter that left it out of either sum would be off by a share
of the disturbance at every particle, hundreds of times the tolerance.
"""

import numpy as np
import pytest
from conftest import SCENES

from taichi_sph.config import scene
from taichi_sph.sph.kernel import w_numpy
from taichi_sph.sph.particles import FLUID
from taichi_sph.sph.solver import Simulation

TANK = ["resolution.dx=0.05", "fluid.gravity=0"]  # uniform density but for the disturbance
NOISE = 1e-3  # relative standard deviation of every particle's density
BUMP = 0.01  # one particle this much denser
U32 = 2.0 ** -24  # float32 unit roundoff


def filter_once(schedule):
    """The disturbed tank before the filter (sorted slots) and the filtered fluid densities,
    slot by slot."""
    s = scene.load(SCENES / "hydrostatic2d.toml", TANK)
    sim = Simulation(s, schedule=schedule)
    state = sim.state()
    pos = state["position"]
    middle = np.array([s.tank.length / 2, s.tank.water_depth / 2])
    bumped = int(np.argmin(np.linalg.norm(pos - middle, axis=1)))  # no wall within 2h
    rng = np.random.default_rng(2026)
    density = state["density"].astype(float) * (1.0 + NOISE * rng.standard_normal(len(pos)))
    density[bumped] *= 1.0 + BUMP
    state["density"] = density
    sim.set_state(**state, time=0.0, step=0)
    sim.prepare_sorted()
    p = sim.particles
    n = p.n_fluid + int(p.ghost_count[None])
    assert int(p.ghost_count[None]) > 0 and n <= p.capacity  # walls in the sums
    x = p.position_s.to_numpy()[:n].astype(float)
    rho = p.density_s.to_numpy()[:n].astype(float)
    tag = p.tag_s.to_numpy()[:n]
    slot_of = sim.grid.sorted_id.to_numpy()[:n]
    sim.run_pass("shepard")
    fluid = np.flatnonzero(tag == FLUID)
    filtered = p.density.to_numpy().astype(float)[slot_of[fluid]]
    bumped_slot = int(np.flatnonzero(slot_of == bumped)[0])
    return s, x, rho, fluid, filtered, bumped_slot


def eq_6_1(s, x, rho, fluid, self_term=True):
    """Eq. 6.1 in float64 for the fluid slots, over every slot within 2h (the mass cancels);
    also each particle's number of terms."""
    r = np.linalg.norm(x[fluid, None, :] - x[None, :, :], axis=2)
    w = w_numpy(r / s.h, s.dim, s.h)  # zero at and beyond 2h, and W(0) on the diagonal
    if not self_term:
        w[np.arange(len(fluid)), fluid] = 0.0
    terms = np.count_nonzero(w, axis=1)
    return w.sum(axis=1) / (w / rho[None, :]).sum(axis=1), terms


@pytest.mark.parametrize("schedule", ["full", pytest.param("striped", marks=pytest.mark.quick)])
def test_shepard_filter_matches_eq_6_1_with_its_self_term(cpu, schedule):
    s, x, rho, fluid, filtered, bumped = filter_once(schedule)
    expected, terms = eq_6_1(s, x, rho, fluid)
    # float32 bound: each sum adds n positive float32 terms (the W / rho_j ones each a product
    # too), so each is within (n + 1) u of its exact value and their quotient within
    # 2 (n + 1) u + u; the kernel's own rounding moves both sums alike and so cancels in the
    # quotient but for the density spread (1e-2) times it. 2 (n + 2) u is about 4e-6 here.
    tolerance = 2.0 * (terms + 2) * U32 * expected
    error = np.abs(filtered - expected)
    worst = int(np.argmax(error / tolerance))
    assert np.all(error <= tolerance), (
        f"slot {fluid[worst]}: filtered {filtered[worst]} against Eq. 6.1's {expected[worst]}")

    # the filter did act, and the reference tells the self term apart: without it every
    # particle would move by a share of its own disturbance (the bumped one by about a
    # quarter of its 1 %), far beyond the tolerance
    before = rho[fluid]
    assert np.abs(filtered - before).max() > 100 * tolerance.max()
    without, _ = eq_6_1(s, x, rho, fluid, self_term=False)
    i = int(np.flatnonzero(fluid == bumped)[0])
    assert abs(expected[i] - without[i]) > 0.1 * BUMP * s.fluid.rho0
    assert np.median(np.abs(expected - without) / tolerance) > 10
