"""Levels of resolution (resolution.levels, docs/physics.md §8.8): static overlapping levels,
each its own Simulation, coupled through bands by a first-order fit.

Measured (cpu, float32, 2026-12-25, AMD EPYC family 26 model 2, 2-core VM):

* hydrostatic2d, dx = 0.02, the fine box x = 0.24-0.76 m and the rest at 0.04 m, 1 s (13,341
  steps): mid-depth pressure 2448 Pa (rho g h 2452.5, -0.2 %; uniform 2446), near the floor 4346
  (uniform 4363, -0.4 %); every level's computing mass 500.0 kg, to the bit, all run; the top
  particle at 0.4917 m (still surface 0.5 m); the largest speed 2.0 cm/s, against 0.97 mm/s
  uniform: a slow circulation where the level boundary meets the free surface (0.9 % of sqrt(g H)).
* piston2d, the accurate preset, the fine level above z = 0.6 m, dx 0.02 then 0.04: the front
  reaches z = 0.40 m at the uniform run's step (0.0 %); after the wave has crossed the level
  boundary and come back to z = 0.75 m, z075 differs from the uniform run by at most 1.53 % of
  the plateau (the reflection). The band's density left to the level's own continuity (the fit's
  velocity alone) gives 4.5 %; the seed preset, whose impulsive front rings at 4.5 coarse
  spacings a wavelength, 9.4 %.
"""

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, assert_resumes_bit_for_bit, use_backend
from test_physics import run_probes

from taichi_sph.config import scene
from taichi_sph.errors import SceneError
from taichi_sph.io import runner
from taichi_sph.io.hdf5 import read_run
from taichi_sph.sph import levels
from taichi_sph.sph.solver import Simulation

STILL = ["resolution.levels=2", "resolution.fine_region=[0.25, 0.75, 0, 0.7]"]
PISTON = ["numerics.preset=accurate"]
PISTON_LEVELS = ["resolution.levels=2", "resolution.fine_region=[0, 0.4, 0.6, 1.1]"]
COARSE_PLATE = ["resolution.dx=0.02", "time.end=0.002"]


def probe_series(name: str, overrides: list[str]):
    """`name` stepped to its end: the Simulation, probe times and values (probes in scene order)."""
    use_backend("cpu")
    s = scene.load(name, overrides)
    sim = levels.simulation(s)
    return (sim, *run_probes(sim, s.time.end))


# -- the regions: who computes where ------------------------------------------------------------

@pytest.mark.quick
@pytest.mark.parametrize("name, overrides", [
    ("plate2d", ["resolution.levels=2"]),
    ("plate2d", ["resolution.levels=3", "resolution.dx=0.005"]),
    ("plate2d", ["resolution.levels=3", "resolution.dx=0.005", 'resolution.symmetry=["x"]']),
    ("plate3d", ["resolution.levels=2", "resolution.dx=0.02", 'resolution.symmetry=["x", "y"]']),
    ("hydrostatic2d", STILL),
])
def test_every_point_of_the_water_is_computed_by_one_level(name, overrides):
    """The levels' computing regions partition the tank: at every site of a lattice finer than
    the finest, exactly one level computes; the particles that compute carry the uniform run's
    mass to rounding (the boxes' faces lie on the coarser lattice's cell faces); a plate's levels
    hold fewer particles than the uniform lattice."""
    s = scene.load(name, overrides)
    regions = s.level_regions()
    uniform = scene.load(name, [o for o in overrides if not o.startswith("resolution.levels")])
    fine = uniform.fluid_lattice()
    rng = np.random.default_rng(1)
    points = fine + rng.uniform(-0.49, 0.49, fine.shape) * s.resolution.dx
    owners = sum(r.computes(points).astype(int) for r in regions)
    assert np.all(owners == 1)
    computing = 0.0
    for level, region in enumerate(regions):
        ls = s.level_scene(level)
        computing += region.computes(ls.fluid_lattice()).sum() * ls.particle_mass
    assert computing == pytest.approx(uniform.n_fluid * uniform.particle_mass, rel=1e-9)
    if s.plate is not None:  # (the small still tank's bands outweigh what its coarse part saves)
        assert s.n_fluid < uniform.n_fluid


@pytest.mark.quick
def test_one_level_is_the_plain_simulation():
    """levels = 1 (the default) builds the Simulation of old: no band, no coupled time step (its
    reference series are held to the bit by test_reference_series)."""
    use_backend("cpu")
    s = scene.load("piston2d", [])
    sim = levels.simulation(s)
    assert type(sim) is Simulation and s.levels == 1 and s.level_region is None
    assert not sim.stepper.coupled and not hasattr(sim.stepper, "dt_imposed")


@pytest.mark.quick
def test_the_band_takes_the_other_levels_fit():
    """One step of the two-level still tank: every band particle of the fine level clear of the
    walls has the density and velocity that levels.fit_numpy gives from the coarse level's
    particles (the ti.func against its numpy twin, from the coarse state before the coupling);
    the first-order fit of the hydrostatic density is exact to 1e-6 even within a spacing of
    the free surface, where Shepard's mean is off by a part in 10^4."""
    use_backend("cpu")
    s = scene.load("hydrostatic2d", STILL)
    sim = levels.simulation(s)
    fine, coarse = sim.sims
    coarse.stepper.dt_imposed[None] = fine.step().dt  # LevelledSimulation.step, its coupling apart
    coarse.step()
    n_f, n_c = fine.particles.n_fluid, coarse.particles.n_fluid
    x_c = coarse.particles.position.to_numpy()[:n_c]
    rho_c, u_c = coarse.particles.density.to_numpy(), coarse.particles.velocity.to_numpy()[:n_c]
    sim._couple()
    x_f = fine.particles.position.to_numpy()[:n_f]
    rho_f, u_f = fine.particles.density.to_numpy(), fine.particles.velocity.to_numpy()[:n_f]
    band = sim.bands[0].band_np.astype(bool)
    support = 2 * coarse.scene.h
    clear = band & (x_f[:, 0] > support) & (x_f[:, 0] < 1 - support) & (x_f[:, 1] > support)
    assert clear.sum() > 100
    near_top = clear & (x_f[:, 1] > 0.48)
    assert near_top.sum() > 5
    from taichi_sph.sph import eos
    for i in np.flatnonzero(clear):
        volume, rho, u = levels.fit_numpy(x_f[i].astype(float), x_c.astype(float), rho_c.astype(float),
                                          u_c.astype(float), coarse.scene.particle_mass, coarse.scene.h)
        assert rho_f[i] == pytest.approx(rho, rel=2e-6)
        np.testing.assert_allclose(u_f[i], u, atol=1e-7)
    hydrostatic = eos.hydrostatic_density(s, x_f[near_top, 1].astype(float))
    np.testing.assert_allclose(rho_f[near_top], hydrostatic, rtol=1e-6)


@pytest.mark.quick
def test_a_levelled_scene_without_probes_gives_no_probe_locations():
    """The recorder's header asks for every probe's location: none, in the scene's axes."""
    use_backend("cpu")
    s = dataclasses.replace(scene.load("hydrostatic2d", STILL), probes=())
    sim = levels.simulation(s)
    assert sim.probes.n == 0 and sim.probes.locations(0.0).shape == (0, 2)


# -- the still tank and the piston: the goals at CI's resolution ---------------------------------

def test_a_still_tank_across_a_level_boundary_stays_hydrostatic():
    """hydrostatic2d with its middle at dx 0.02 and the rest at 0.04, to 0.5 s (1 s in
    docs/levels.md, the same bounds met): mid-depth pressure within 1 % of rho g h (measured
    +0.39 %); near the floor within 1 % of the uniform run (-0.08 %); the mass that computes
    exact; no particle above the still surface; the spurious flow at the level boundary below
    1.5 % of sqrt(g H) (2.2 cm/s, 1.0 %)."""
    sim, t, v = probe_series("hydrostatic2d", STILL + ["time.end=0.5"])
    _, t_u, v_u = probe_series("hydrostatic2d", ["time.end=0.5"])
    s = sim.scene
    rho_g = s.fluid.rho0 * s.fluid.gravity
    assert v[-1, 0] == pytest.approx(rho_g * 0.25, rel=0.01)
    assert v[-1, 1] == pytest.approx(v_u[-1, 1], rel=0.01)
    rows = sim.level_counts()
    assert sum(r["mass"] for r in rows) == pytest.approx(s.fluid.rho0 * 1.0 * 0.5, rel=1e-12)
    assert [r["computing"] + r["band"] for r in rows] == [r["particles"] for r in rows]
    assert all(r["covered"] == r["band"] for r in rows)  # the water covers every band
    frame = sim.frame()
    active = frame["active"].astype(bool)
    assert frame["position"][active, 1].max() < s.tank.water_depth
    speed = np.linalg.norm(frame["velocity"][active], axis=1).max()
    assert speed < 0.015 * np.sqrt(s.fluid.gravity * s.tank.water_depth)


def test_a_pressure_wave_crosses_a_level_boundary_without_reflection():
    """piston2d (accurate preset) with a level boundary at z = 0.6 m, dx 0.02 above and 0.04
    below, against the uniform run: the front reaches z = 0.40 m within 2 % of the uniform run's
    time; after the wave has met the boundary and any reflection has come back to z = 0.75 m
    (5.5 ms), z075 differs from the uniform run by less than 2 % of the plateau (measured 1.53 %)."""
    _, t, v = probe_series("piston2d", PISTON + PISTON_LEVELS)
    _, t_u, v_u = probe_series("piston2d", PISTON)
    s = scene.load("piston2d", PISTON)
    plateau = s.fluid.rho0 * s.c0 * s.plate.velocity
    z075, z040 = 1, 2
    front, front_u = t[np.argmax(v[:, z040] > plateau / 2)], t_u[np.argmax(v_u[:, z040] > plateau / 2)]
    assert front == pytest.approx(front_u, rel=0.02)
    late = t_u > 0.0055
    reflected = np.abs(np.interp(t_u, t, v[:, z075]) - v_u[:, z075])[late].max()
    assert reflected < 0.02 * plateau


# -- the run: files, frames, resume -------------------------------------------------------------

def test_a_levelled_run_writes_the_whole_tank_and_resumes_bit_for_bit(tmp_path, monkeypatch):
    """plate2d at dx 0.02 with two levels through the run loop: frames hold every level's
    particles (the band not active, `level` per particle), the probes come from the finest
    level, `render` draws its finest level; interrupted at step 40 and resumed, the
    uninterrupted series to the bit."""
    use_backend("cpu")
    overrides = COARSE_PLATE + ["resolution.levels=2"]
    s = scene.load("plate2d", overrides)
    whole = tmp_path / "whole.h5"
    runner.run(s, whole, force=True, progress=False, overrides=overrides)
    want = read_run(whole)
    frame = want.frame(-1)
    assert len(frame["position"]) == s.n_fluid == want.attrs["n_fluid"]
    assert set(np.unique(frame["level"])) == {0, 1}
    regions = s.level_regions()
    active = frame["active"].astype(bool)
    lattice = np.concatenate([regions[lv].computes(s.level_scene(lv).fluid_lattice()) for lv in range(2)])
    np.testing.assert_array_equal(active, lattice)
    assert want.probes["P2"].max() > 1e5

    from taichi_sph.render import FrameOptions
    from taichi_sph.render.movie import render_file
    done = render_file(whole, tmp_path / "whole.mp4", size=(320, 200), stills=(0.002,),
                       options=FrameOptions(mode="particles", region=(2.5, 3.5, 0.5, 1.3)))
    assert done["frames"] == len(want.frame_keys) and len(done["stills"]) == 1  # the finest level drawn

    assert_resumes_bit_for_bit(s, levels.simulation(s), want, tmp_path / "interrupted.h5", 40, overrides, monkeypatch)


def test_a_levelled_quarter_plate3d_reads_the_uniform_quarters_impact(tmp_path):
    """plate3d's quarter (mirror planes x and y) at dx 0.02 with a second level at 0.04, to
    1 ms, against the uniform quarter: every probe's peak and impulses within 1e-4 (near the
    plate the fine level's particles are the uniform lattice's until the level boundary's
    influence has come back, measured equal to the bit), in fewer particles."""
    use_backend("cpu")
    base = ["resolution.dx=0.02", "time.end=0.001", 'resolution.symmetry=["x", "y"]', "output.frame_every=0",
            "output.frame_times=[]"]
    files = {}
    for tag, extra in (("uniform", []), ("levels", ["resolution.levels=2"])):
        s = scene.load("plate3d", base + extra)
        files[tag] = tmp_path / f"{tag}.h5"
        runner.run(s, files[tag], force=True, progress=False, overrides=base + extra)
    from taichi_sph.analysis.report import probe_report
    want = {r["probe"]: r for r in probe_report(read_run(files["uniform"]))}
    got = {r["probe"]: r for r in probe_report(read_run(files["levels"]))}
    assert set(got) == {"P1", "P2", "P3", "Y1", "Y3"}
    for name, row in want.items():
        for measure in ("peak_pa", "impulse_seed_pa_s", "impulse_integral_pa_s"):
            assert got[name][measure] == pytest.approx(row[measure], rel=1e-4), (name, measure)
    assert read_run(files["levels"]).attrs["n_fluid"] < read_run(files["uniform"]).attrs["n_fluid"]


# -- bad input ------------------------------------------------------------------------------------

@pytest.mark.quick
@pytest.mark.parametrize("name, overrides, words", [
    ("plate2d", ["resolution.levels=0"], ["resolution.levels", ">= 1"]),
    ("plate2d", ["resolution.levels=1.5"], ["resolution.levels"]),
    ("plate2d", ["resolution.levels=6"], ["resolution.levels = 6", "too coarse", "expected resolution.levels <= 5"]),
    ("plate2d", ["resolution.levels=2", "resolution.fine_region=[2, 7, 0.5, 1.3]"],
     ["resolution.fine_region", "along x", "not inside the tank"]),
    ("plate2d", ["resolution.levels=2", "resolution.fine_region=[2, 4]"],
     ["resolution.fine_region", "expected 4 numbers"]),
    ("plate3d", ["resolution.levels=2", "resolution.fine_region=[0.5, 1, 0.5, 1.7, 0.2, 0.5]"],
     ["resolution.fine_region", "along y"]),
    ("plate2d", ["resolution.levels=2", "resolution.fine_region=[2.9, 3.1, 0.5, 1.3]"],
     ["resolution.fine_region", "misses the plate's sweep along x"]),
    ("hydrostatic2d", ["resolution.levels=2"], ["resolution.levels", "no [plate]", "resolution.fine_region"]),
    ("plate2d_air", ["resolution.levels=2"], ["resolution.levels", "[air]"]),
    ("plate3d", ['resolution.symmetry=["x", "y"]', "resolution.levels=3", "resolution.level_margin=0.6"],
     ["resolution.levels = 3", "level 2", "no water", "expected resolution.levels <= 2"]),
    ("plate2d", ["resolution.levels=3", "resolution.level_margin=0.05"],
     ["resolution.level_margin = 0.05", "expected resolution.level_margin >="]),
])
def test_impossible_levels_are_refused(name, overrides, words):
    with pytest.raises(SceneError) as err:
        scene.load(name, overrides)
    message = str(err.value)
    assert all(w in message for w in words), message


def test_the_command_line_refuses_bad_levels_with_exit_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "run", "hydrostatic2d", "--set", "resolution.levels=2",
                           "--out", str(tmp_path / "x.h5"), "--quiet"], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, env={**os.environ, "TAICHI_SPH_KEEP_AWAKE": "off"})
    assert proc.returncode == 2, proc.stderr
    assert "resolution.fine_region" in proc.stderr
    assert not (tmp_path / "x.h5").exists()


@pytest.mark.quick
def test_bench_refuses_the_yardstick_for_a_levelled_scene():
    """The yardstick is one plain loop at one spacing: with levels it would time something else."""
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "bench", "--case", "plate2d", "--dx", "0.04",
                           "--set", "resolution.levels=2", "--yardstick", "--steps", "5"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "TAICHI_SPH_KEEP_AWAKE": "off"})
    assert proc.returncode == 2, proc.stderr
    assert "--yardstick" in proc.stderr and "resolution.levels" in proc.stderr

