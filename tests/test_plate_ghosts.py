"""The plate's ghosts' normal velocity (boundary.plate_ghost_velocity): the seed's mirror
2 V_plate - u, or the plate's own V_plate (as Adami, Hu & Adams 2012 take the wall velocity
in the continuity equation); and their pressure (boundary.plate_ghost_pressure): their
source's, or 2 p* - p from the wall's acoustic Riemann problem, p* = p + rho c0 w.

The mirror makes the impulsive contact ring: on the piston the plate reads 1.6x the acoustic
pressure rho0 c0 V (1 + 2V/c0) after its first rise and swings about it for the whole run.
With the plate's velocity the same piston peaks within 15 % of theory and holds its plateau
within 5 %.
"""

import functools

import numpy as np
import pytest
from conftest import SCENES
from test_physics import run_probes

from taichi_sph.analysis import series
from taichi_sph.config import scene
from taichi_sph.sph.particles import PARKED, PLATE_GHOST
from taichi_sph.sph.solver import Simulation


def with_random_velocities(overrides, speed, seed):
    """plate2d at dx = 0.04 with every fluid velocity component uniform in [-speed, speed],
    its ghosts placed and every slot gathered (no step taken)."""
    s = scene.load(SCENES / "plate2d.toml", ["resolution.dx=0.04", *overrides])
    sim = Simulation(s)
    state = sim.state()
    rng = np.random.default_rng(seed)
    state["velocity"] = rng.uniform(-speed, speed, state["velocity"].shape).astype(state["velocity"].dtype)
    sim.set_state(**state, time=0.0, step=0)
    sim.prepare_sorted()
    return s, sim


@pytest.mark.parametrize("rule", [pytest.param("mirror", marks=pytest.mark.quick), "plate"])
def test_plate_ghosts_take_the_chosen_normal_velocity(cpu, rule):
    """Every live ghost of the plate's bottom face: tangential velocity its source's, normal
    velocity 2 V - u_n (mirror) or V (plate), V the plate's (downward) velocity."""
    s, sim = with_random_velocities([f"boundary.plate_ghost_velocity={rule}"], speed=1.0, seed=3)
    _, plate_speed, _ = sim.plate_motion(0.0)
    p = sim.particles
    tag, source = p.tag.to_numpy(), p.source.to_numpy()
    velocity, position = p.velocity.to_numpy(), p.position.to_numpy()
    bottom = PLATE_GHOST + 2 * (s.dim - 1)  # face 2a is the low face of axis a
    ghosts = np.flatnonzero((tag == bottom) & (position[:, -1] < 0.5 * PARKED))
    assert len(ghosts) > 5
    u = velocity[source[ghosts]]
    np.testing.assert_allclose(velocity[ghosts, 0], u[:, 0], atol=1e-6)
    wall = -plate_speed
    expected = 2.0 * wall - u[:, -1] if rule == "mirror" else np.full(len(ghosts), wall)
    np.testing.assert_allclose(velocity[ghosts, -1], expected, atol=1e-5)


@functools.cache  # two tests compare against the plate's-velocity run
def piston_plate_pressure(rule, pressure="copy"):
    s = scene.load(SCENES / "piston2d.toml", [f"boundary.plate_ghost_velocity={rule}",
                                              f"boundary.plate_ghost_pressure={pressure}"])
    sim = Simulation(s)
    t, p = run_probes(sim, s.time.end)
    theory = series.acoustic_theory(s.fluid.rho0, s.c0, s.plate.velocity)
    return s, t, p[:, [pr.name for pr in s.probes].index("plate")] / theory


def test_the_plates_velocity_removes_the_ringing_that_the_mirror_makes(cpu):
    s, _, mirror = piston_plate_pressure("mirror")
    _, t_plate, plate = piston_plate_pressure("plate")
    settled = t_plate > 0.125 * s.time.end  # after the rise (about 8 dx / c0 = 1.6 ms here)
    assert mirror.max() > 1.3
    assert plate.max() < 1.15
    assert plate[settled].mean() == pytest.approx(1.0, abs=0.05)
    assert plate[settled].min() > 0.8  # no deep swing below the plateau either (mirror: 0.63)


@pytest.mark.parametrize("rule", ["plate", "mirror"])
def test_riemann_ghosts_carry_the_walls_acoustic_pressure(arch, rule):
    """Every live plate ghost (any face) has pressure 2 p* - p_s, p* = max(p_s + rho_s c0 w,
    floor) and w = (V_wall - u_s) . e, the speed at which the wall closes on the source, e the
    unit vector from the ghost to its source, whichever velocity the ghosts carry; tank ghosts
    keep their source's pressure. Random velocities give w of both signs, so the cavitation
    floor is reached too (the plate starts at 4 m/s; the water gets up to 8)."""
    s, sim = with_random_velocities([f"boundary.plate_ghost_velocity={rule}", "boundary.plate_ghost_pressure=riemann"],
                                    speed=8.0, seed=5)
    _, plate_speed, _ = sim.plate_motion(0.0)
    p = sim.particles
    n = p.n_fluid + min(int(p.ghost_count[None]), p.ghost_capacity)
    order = sim.grid.sorted_id.to_numpy()[:n]
    pressure = np.empty(n)
    pressure[order] = p.pressure_s.to_numpy()[:n]
    tag, source = p.tag.to_numpy()[:n], p.source.to_numpy()[:n]
    velocity, position = p.velocity.to_numpy()[:n], p.position.to_numpy()[:n]
    rho = p.density.to_numpy()[source].astype(np.float64)
    copied = s.fluid.rho0 * s.c0 ** 2 / 7 * ((rho / s.fluid.rho0) ** 7 - 1)
    live = position[:, -1] < 0.5 * PARKED
    plate, tank = live & (tag >= PLATE_GHOST), live & (tag > 0) & (tag < PLATE_GHOST)
    e = position[source] - position
    wall_velocity = np.zeros(s.dim)
    wall_velocity[-1] = -plate_speed  # the plate moves down; its side faces have no normal velocity
    w = np.einsum("ij,ij->i", wall_velocity - velocity[source], e) / np.linalg.norm(e, axis=1).clip(1e-30)
    wall = np.maximum(copied + rho * s.c0 * w, s.fluid.min_pressure)
    assert plate.sum() > 10 and tank.sum() > 20
    assert (wall[plate] == s.fluid.min_pressure).any() and (wall[plate] > 1e5).any()
    np.testing.assert_allclose(pressure[plate], (2 * wall - copied)[plate], rtol=1e-4, atol=2e3)
    np.testing.assert_allclose(pressure[tank], copied[tank], rtol=1e-4, atol=1e2)


def test_riemann_ghosts_give_the_acoustic_pressure_from_contact(cpu):
    """On the piston the Riemann wall reads rho0 c0 V from the first step, where the plate's
    velocity alone rises over several dx / c0; neither rings."""
    s, t, plate = piston_plate_pressure("plate")
    _, t_riemann, riemann = piston_plate_pressure("plate", "riemann")
    early = t_riemann < 4 * s.resolution.dx / s.c0  # the plate rule's rise
    assert riemann[early].mean() > plate[t < 4 * s.resolution.dx / s.c0].mean() + 0.2
    assert riemann[0] == pytest.approx(1.0 / (1 + 2 * s.plate.velocity / s.c0), rel=0.1)  # rho0 c0 V
    assert riemann.max() < 1.15
    assert riemann.mean() == pytest.approx(1.0, abs=0.05)
