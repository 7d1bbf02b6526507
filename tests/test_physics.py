"""Physics against analytic anchors: hydrostatic tank, piston, and the 2D plate on two backends.

Tolerances are the solver's goals: hydrostatic pressure within 2 %, piston
pressure rho0 c0 V (1 + 2V/c0) and front speed c0 within 5 %, backends within 5 %.
"""

import numpy as np
import pytest
from conftest import SCENES, use_backend

from taichi_sph.analysis import series
from taichi_sph.config import scene
from taichi_sph.sph.solver import Simulation


def run_probes(sim, until):
    times, values = [], []
    while sim.time < until:
        sim.step()
        if sim.probe_rows == sim.probes.chunk:
            t, v = sim.take_probe_rows()
            times.append(t)
            values.append(v)
    t, v = sim.take_probe_rows()
    times.append(t)
    values.append(v)
    return np.concatenate(times), np.concatenate(values)


def test_hydrostatic_tank_stays_hydrostatic(cpu):
    check_hydrostatic("hydrostatic2d.toml")


def check_hydrostatic(scene_file):
    """After 0.4 s the probes read rho0 g (H - z) within 2 %, every particle is inside the
    tank, and the kinetic energy is negligible against g H."""
    s = scene.load(SCENES / scene_file, ["time.end=0.5"])
    sim = Simulation(s)
    t, p = run_probes(sim, s.time.end)
    g, rho0, depth = s.fluid.gravity, s.fluid.rho0, s.tank.water_depth
    late = t > 0.4
    for k, probe in enumerate(s.probes):
        expected = rho0 * g * (depth - probe.position[-1])
        measured = p[late, k].mean()
        assert measured == pytest.approx(expected, rel=0.02), probe.name
    frame = sim.frame()
    x = frame["position"]
    assert x[:, -1].min() >= 0.0 and np.all(x[:, :-1] >= 0.0) and np.all(x[:, :-1] <= s.tank_extent)
    # kinetic energy per unit mass against the potential scale g H: small and not growing
    speed2 = (frame["velocity"] ** 2).sum(axis=1)
    assert 0.5 * speed2.mean() < 1e-4 * g * depth
    assert np.sqrt(speed2.max()) < 0.05 * np.sqrt(g * depth)


@pytest.mark.parametrize("velocity,c0,end", [(2.0, 100.0, 0.008),
                                              pytest.param(4.0, 200.0, 0.004, marks=pytest.mark.quick)])
def test_piston_pressure_and_front_speed(cpu, velocity, c0, end):
    check_piston("piston2d.toml", [f"plate.velocity={velocity}", f"fluid.c0={c0}", f"time.end={end}"])


def check_piston(scene_file, overrides=()):
    """Front speed c0 and pressure rho0 c0 V (1 + 2V/c0), each within 5 %, for a piston scene
    with probes `plate` (on it), `z075` and `z040` (fixed, upper and lower)."""
    s = scene.load(SCENES / scene_file, list(overrides))
    velocity, c0, end = s.plate.velocity, s.c0, s.time.end
    sim = Simulation(s)
    t, p = run_probes(sim, s.time.end)
    theory = series.acoustic_theory(s.fluid.rho0, c0, velocity)
    names = [pr.name for pr in s.probes]
    depth = s.tank.water_depth
    upper, lower = s.probes[names.index("z075")], s.probes[names.index("z040")]
    # front arrival: where each fixed probe first reaches half the theory pressure
    arrive_upper = series.contact_time(t, p[:, names.index("z075")], 0.5 * theory)
    arrive_lower = series.contact_time(t, p[:, names.index("z040")], 0.5 * theory)
    front_speed = (upper.position[-1] - lower.position[-1]) / (arrive_lower - arrive_upper)
    assert front_speed == pytest.approx(c0, rel=0.05)
    # behind the front: the plateau at the upper probe, after the front has passed it by
    # a quarter of the run and before the floor's reflection could return
    k = names.index("z075")
    window = (t > arrive_upper + 0.25 * end) & (t < min(end, (2 * depth - upper.position[-1]) / c0))
    assert window.sum() > 20
    assert p[window, k].mean() == pytest.approx(theory, rel=0.05)
    # and on the plate itself, over the same time
    plate = p[(t > 0.25 * end) & (t < end), names.index("plate")]
    assert plate.mean() == pytest.approx(theory, rel=0.05)


def plate_p2_peak(arch, dx=0.04, end=0.002):
    use_backend(arch)
    # C = 0.2, the seed's value: the shipped scene's 0.1 guards the long aerated runs; over
    # this 2 ms the seed's step is stable, and at dx = 0.04 the acoustic window is only
    # ~12 steps long at C = 0.2, so the first-order Euler error already shows at 0.1 (0.88)
    s = scene.load(SCENES / "plate2d.toml", [f"resolution.dx={dx}", f"time.end={end}", "time.cfl=0.2"])
    sim = Simulation(s)
    t, p = run_probes(sim, s.time.end)
    return s, t, p


def test_plate2d_runs_through_impact_and_backends_agree():
    s, t, p_cpu = plate_p2_peak("cpu")
    names = [pr.name for pr in s.probes]
    p2 = p_cpu[:, names.index("P2")]
    theory = series.acoustic_theory(s.fluid.rho0, s.c0, s.plate.velocity)
    check = series.acoustic_check(t, p2, s.fluid.rho0, s.c0, s.plate.velocity, s.plate.width / 2)
    assert check.ratio == pytest.approx(1.0, abs=0.10)
    assert check.overshoot < 1.8
    # the case is symmetric about the plate centre
    np.testing.assert_allclose(p_cpu[:, names.index("P1")], p_cpu[:, names.index("P3")], rtol=0.02,
                               atol=0.01 * theory)
    from conftest import arch_available
    if not arch_available("vulkan"):
        pytest.skip("vulkan is not available: cpu half checked")
    _, _, p_vk = plate_p2_peak("vulkan")
    assert p_vk[:, names.index("P2")].max() == pytest.approx(p2.max(), rel=0.05)
