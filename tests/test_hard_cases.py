"""Hard cases: each scene variant runs to its end at coarse resolution without blowing up.

The README's "Hard cases" table lists each with its full-resolution result. Two more hard
cases live in test_robustness.py: f32 against f64 on the P2 peak, and the still tank while
the plate falls towards it from above.
"""

import h5py
import numpy as np
import pytest

from taichi_sph import analysis, runner, scene
from taichi_sph.solver import Simulation

from conftest import SCENES

COARSE = "resolution.dx=0.04"


def load(name, *overrides):
    return scene.load(SCENES / name, [COARSE, *overrides])


def run_to_end(s, every=0, watch=None):
    """Step `s` to its end time; call watch(sim) every `every` steps. Returns (sim, t, p)."""
    sim = Simulation(s)
    times, values = [], []
    while sim.time < s.time.end:
        sim.step()
        if sim.probe_rows == sim.probes.chunk:
            t, v = sim.take_probe_rows()
            times.append(t)
            values.append(v)
        if watch is not None and sim.step_count % every == 0:
            watch(sim)
    t, v = sim.take_probe_rows()
    return sim, np.concatenate(times + [t]), np.concatenate(values + [v])


def check_impact(s, t, p, tolerance):
    names = [pr.name for pr in s.probes]
    check = analysis.acoustic_check(t, p[:, names.index("P2")], s.fluid.rho0, s.c0, s.plate.velocity,
                                    s.plate.width / 2)
    assert check.ratio == pytest.approx(1.0, abs=tolerance)
    assert check.overshoot < 1.8  # ringing bounded, as for the seed's case
    assert np.all(np.isfinite(p))


def test_physical_sound_speed_1480(cpu):
    # The seed found its scheme unstable above c0 = 350 m/s. dt shrinks with 1/c0, so at
    # C = 0.1 Shepard's every-10-steps filter acts 4x as often per second as at 350 m/s and
    # damps the acoustic plateau (ratio 0.86 here); C = 0.2 keeps the filter's rate near the
    # seed's (ratio 0.97). The run goes 4 ms, 50 acoustic transits of the half plate.
    s = load("plate2d.toml", "fluid.c0=1480", "time.cfl=0.2", "time.end=0.004")
    _, t, p = run_to_end(s)
    check_impact(s, t, p, 0.10)


def test_fast_plate_into_the_most_aerated_water(cpu):
    # V = 7 m/s into 1.6 % aeration (c0 = 86 m/s, Mach 0.08), the scene's own settings, to its end
    s = load("plate2d.toml", "plate.velocity=7", "fluid.aeration=0.016", "fluid.c0=86")
    sim, t, p = run_to_end(s)
    assert sim.time >= s.time.end
    check_impact(s, t, p, 0.10)


def test_no_water_passes_through_a_thin_plate(cpu):
    # A 0.012 m plate is a ninth of the kernel support at dx = 0.04 (2h = 0.104 m). Start it
    # 0.2 m under the surface, so 0.19 m of water lies on its top face, and drive it down at
    # 1 m/s for 50 ms. Every 5 steps (0.1 mm of relative travel), no particle that is over
    # the plate on both looks may change side.
    s = load("plate2d.toml", "plate.gap=-0.2", "plate.velocity=1", "time.end=0.05")
    centre, half, thickness = s.plate_centre[0], s.plate_half_size[0], s.plate.thickness
    last = {}
    crossings = []

    def watch(sim):
        x = sim.state()["position"]
        over = np.abs(x[:, 0] - centre) < half
        side = np.sign(x[:, 1] - (s.plate_bottom(sim.time) + thickness / 2))
        if last:
            crossings.extend(np.flatnonzero(over & last["over"] & (side != last["side"])))
        last.update(over=over, side=side)

    sim, t, p = run_to_end(s, every=5, watch=watch)
    assert crossings == []
    x = sim.state()["position"]
    top = s.plate_bottom(sim.time) + thickness
    on_top = (np.abs(x[:, 0] - centre) < half) & (x[:, 1] > top) & (x[:, 1] < top + 2 * s.h)
    assert on_top.sum() >= 4  # water still rests on the top face, within a kernel support
    assert np.all(p[-100:] > 0)  # the bottom face stays wet


def test_splash_leaving_the_domain_is_retired_and_counted(cpu, tmp_path):
    # A domain only 0.15 m above the surface: the edge jets at 7 m/s leave it within 20 ms
    s = load("plate2d.toml", "plate.velocity=7", "tank.height=1.15", "time.end=0.025",
             "output.frame_every=0.005")
    out = tmp_path / "splash.h5"
    summary = runner.run(s, out, progress=False)
    assert summary.status == "complete" and summary.retired > 0
    with h5py.File(out, "r") as f:
        assert f.attrs["retired"] == summary.retired
        frames = [f["frames"][k] for k in sorted(f["frames"])]
        counts = [g.attrs["retired"] for g in frames]
        assert counts[0] == 0 and counts[-1] == summary.retired and counts == sorted(counts)
        last = frames[-1]
        active = last["active"][...].astype(bool)
        assert np.sum(~active) == summary.retired
        z = last["position"][...][:, 1]
        assert np.all(z[active] <= s.tank.height) and np.all(np.isfinite(last["pressure"][...]))


def test_still_tank_for_two_seconds(cpu):
    # 13,000 steps of a still tank. Bounds: no particle through a wall, the free surface
    # within 0.1 dx of where it started, speeds below 0.5 % of sqrt(g H), and the pressure
    # at the probes within 10 % of rho0 g (H - z).
    s = load("hydrostatic2d.toml", "time.end=2.0")
    start = s.fluid_lattice()
    surface = start[:, 1] == start[:, 1].max()
    sim, t, p = run_to_end(s)
    x = sim.state()["position"]
    assert x[:, 0].min() >= 0 and x[:, 0].max() <= s.tank.length and x[:, 1].min() >= 0
    drift = np.abs(x[surface, 1] - start[surface, 1]).max()
    assert drift < 0.1 * s.resolution.dx
    speed = np.linalg.norm(sim.state()["velocity"], axis=1).max()
    assert speed < 0.005 * np.sqrt(s.fluid.gravity * s.tank.water_depth)
    for k, probe in enumerate(s.probes):
        expected = s.fluid.rho0 * s.fluid.gravity * (s.tank.water_depth - probe.position[1])
        assert p[t > 1.9, k].mean() == pytest.approx(expected, rel=0.10), probe.name
