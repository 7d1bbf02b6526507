"""The plate's ghosts' normal velocity (boundary.plate_ghost_velocity): the seed's mirror
2 V_plate - u, or the plate's own V_plate (as Adami, Hu & Adams 2012 take the wall velocity
in the continuity equation).

The mirror makes the impulsive contact ring: on the piston the plate reads 1.6x the acoustic
pressure rho0 c0 V (1 + 2V/c0) after its first rise and swings about it for the whole run.
With the plate's velocity the same piston peaks within 15 % of theory and holds its plateau
within 5 %.
"""

import numpy as np
import pytest

from taichi_sph import analysis, scene
from taichi_sph.particles import PARKED, PLATE_GHOST
from taichi_sph.solver import Simulation

from conftest import SCENES
from test_physics import run_probes


@pytest.mark.parametrize("rule", ["mirror", "plate"])
def test_plate_ghosts_take_the_chosen_normal_velocity(cpu, rule):
    """Every live ghost of the plate's bottom face: tangential velocity its source's, normal
    velocity 2 V - u_n (mirror) or V (plate), V the plate's (downward) velocity."""
    s = scene.load(SCENES / "plate2d.toml", ["resolution.dx=0.04", f"boundary.plate_ghost_velocity={rule}"])
    sim = Simulation(s)
    state = sim.state()
    rng = np.random.default_rng(3)
    state["velocity"] = rng.uniform(-1.0, 1.0, state["velocity"].shape).astype(state["velocity"].dtype)
    sim.set_state(**state, time=0.0, step=0)
    sim.prepare_sorted()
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


def piston_plate_pressure(rule):
    s = scene.load(SCENES / "piston2d.toml", [f"boundary.plate_ghost_velocity={rule}"])
    sim = Simulation(s)
    t, p = run_probes(sim, s.time.end)
    theory = analysis.acoustic_theory(s.fluid.rho0, s.c0, s.plate.velocity)
    return s, t, p[:, [pr.name for pr in s.probes].index("plate")] / theory


def test_the_plates_velocity_removes_the_ringing_that_the_mirror_makes(cpu):
    s, _, mirror = piston_plate_pressure("mirror")
    _, t_plate, plate = piston_plate_pressure("plate")
    settled = t_plate > 0.125 * s.time.end  # after the rise (about 8 dx / c0 = 1.6 ms here)
    assert mirror.max() > 1.3
    assert plate.max() < 1.15
    assert plate[settled].mean() == pytest.approx(1.0, abs=0.05)
    assert plate[settled].min() > 0.8  # no deep swing below the plateau either (mirror: 0.63)
