"""The two time-stepping schemes: the seed's Euler and the optional Verlet (Monaghan 1994).

The seed's Euler step amplifies every oscillation a little each step, and only the Shepard
filter holds it; Verlet is neutrally stable at the same cost. These tests pin both facts and
check that Verlet's extra state (step n-1) survives a checkpoint.
"""

import numpy as np
import pytest
from conftest import SCENES
from test_physics import run_probes

from taichi_sph.analysis import series
from taichi_sph.config import scene
from taichi_sph.sph.solver import BlowUp, Simulation

UNFILTERED_TANK = ["resolution.dx=0.04", "time.shepard_every=0", "time.end=0.5"]
# the README's fast setting: Verlet at three times the seed's Courant number
VERLET_PLATE = ["resolution.dx=0.04", "time.scheme=verlet", "time.cfl=0.3", "time.end=0.002"]


@pytest.mark.quick
def test_euler_without_the_filter_blows_up_in_a_still_tank(cpu):
    s = scene.load(SCENES / "hydrostatic2d.toml", UNFILTERED_TANK)
    sim = Simulation(s)
    with pytest.raises(BlowUp):
        run_probes(sim, s.time.end)


def test_verlet_without_the_filter_keeps_a_still_tank_still(cpu):
    s = scene.load(SCENES / "hydrostatic2d.toml", [*UNFILTERED_TANK, "time.scheme=verlet"])
    sim = Simulation(s)
    t, p = run_probes(sim, s.time.end)
    speed = np.linalg.norm(sim.state()["velocity"], axis=1).max()
    assert speed < 0.005  # m/s; Euler reaches ~3 m/s before it blows up at t = 0.28 s
    late = t > 0.4
    for k, probe in enumerate(s.probes):
        expected = s.fluid.rho0 * s.fluid.gravity * (s.tank.water_depth - probe.position[-1])
        assert p[late, k].mean() == pytest.approx(expected, rel=0.03), probe.name


def test_verlet_plate_impact_at_three_times_the_seeds_courant_number(cpu):
    s = scene.load(SCENES / "plate2d.toml", VERLET_PLATE)
    sim = Simulation(s)
    t, p = run_probes(sim, s.time.end)
    p2 = p[:, [pr.name for pr in s.probes].index("P2")]
    check = series.acoustic_check(t, p2, s.fluid.rho0, s.c0, s.plate.velocity, s.plate.width / 2)
    assert check.ratio == pytest.approx(1.0, abs=0.10) and check.overshoot < 1.8


def test_verlet_resumes_bit_for_bit_from_its_state(cpu):
    # 45 steps cross one of the scheme's Euler steps (every 40): a resume must carry step n-1
    s = scene.load(SCENES / "plate2d.toml", VERLET_PLATE)  # the scene above: its kernels are compiled
    straight = Simulation(s)
    for _ in range(45):
        straight.step()
    want = straight.state()

    first = Simulation(s)
    for _ in range(25):
        first.step()
    saved = first.state()
    assert "velocity_prev" in saved and "density_prev" in saved
    resumed = Simulation(s)
    resumed.set_state(**saved, time=first.time, step=first.step_count)
    for _ in range(20):
        resumed.step()
    got = resumed.state()
    for key in want:
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)
