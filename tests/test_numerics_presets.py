"""The numerics presets (docs/accuracy.md): how a preset combines with a scene's own keys, and
the accurate preset against the analytic anchors it was chosen on.

Tolerances: the accurate preset's goals (docs/accuracy.md) where a coarse run can meet them
(the piston's front peak at most 1.10 of rho0 c0 V (1 + 2V/c0) at both depths and its plateau
within 2 %; a still tank within 1 %); for the coarse plate impact, bounds set from the measured
figures with a margin (at dx = 0.04: the one-sweep preset of fb958f0 0.943 and 1.065, 2026-12-21,
`taichi-sph report --json`; the two-sweep preset before it 0.952 and 1.037, 2026-12-15; the
seed's scheme 0.875 and 1.465).
"""

import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT
from test_physics import run_probes

from taichi_sph.analysis import series
from taichi_sph.config import scene
from taichi_sph.config.scene import PRESETS
from taichi_sph.errors import SceneError
from taichi_sph.sph.solver import Simulation

ACCURATE = "numerics.preset=accurate"


def value(s, section, key):
    return getattr(getattr(s, section), key)


@pytest.mark.quick
def test_the_default_preset_is_the_seeds_scheme_as_the_scene_gives_it():
    s = scene.load("plate2d")
    assert s.numerics.preset == "seed"
    for (section, key), seed_value in PRESETS["seed"].items():
        assert value(s, section, key) == seed_value, f"{section}.{key}"
    assert s.time.cfl == 0.1  # the scene's own time step, which the seed preset leaves alone


@pytest.mark.quick
def test_a_preset_from_set_replaces_the_files_numerics_and_set_keys_win():
    s = scene.load("plate2d", [ACCURATE])
    for (section, key), accurate_value in PRESETS["accurate"].items():
        assert value(s, section, key) == accurate_value, f"{section}.{key}"
    assert s.time.cfl != 0.1  # plate2d's file says 0.1: a preset given with --set wins over the file
    s = scene.load("plate2d", [ACCURATE, "time.cfl=0.15", "fluid.delta_sph=0"])
    assert s.time.cfl == 0.15 and s.fluid.delta_sph == 0.0 and s.time.scheme == "symplectic1"


@pytest.mark.quick
def test_keys_in_a_file_win_over_the_preset_the_file_names(tmp_path):
    text = (ROOT / "scenes" / "piston2d.toml").read_text()
    path = tmp_path / "tuned.toml"
    path.write_text(text.replace("[time]\n", "[time]\ncfl = 0.15\n", 1) + '\n[numerics]\npreset = "accurate"\n')
    s = scene.load(path)
    assert s.numerics.preset == "accurate" and s.time.scheme == "symplectic1"
    assert s.time.cfl == 0.15
    assert scene.load(path, [ACCURATE]).time.cfl == PRESETS["accurate"][("time", "cfl")]


@pytest.mark.quick
def test_a_bad_preset_is_refused_naming_the_key():
    with pytest.raises(SceneError, match=r"numerics\.preset = 'fast': expected one of seed, accurate"):
        scene.load("plate2d", ["numerics.preset=fast"])
    done = subprocess.run([sys.executable, "-m", "taichi_sph", "run", "plate2d", "--set", "numerics.preset=fast"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert "numerics.preset" in lines[-1] and "'fast'" in lines[-1]


def piston_front(dx, velocity, extra=()):
    """(front peak / theory at 0.25 m and 0.6 m below the surface, plateau / theory at 0.25 m);
    `extra` overrides after the preset's (tests/test_symplectic1.py: another time scheme)."""
    s = scene.load("piston2d", [ACCURATE, f"resolution.dx={dx}", f"plate.velocity={velocity}", "tank.height=1.2",
                                "time.end=0.0095", *extra])
    t, p = run_probes(Simulation(s), s.time.end)
    theory = series.acoustic_theory(s.fluid.rho0, s.c0, velocity)
    names = [pr.name for pr in s.probes]
    upper, lower = p[:, names.index("z075")], p[:, names.index("z040")]
    arrive = series.contact_time(t, upper, 0.5 * theory)
    behind = (t > arrive + 0.25 * s.time.end) & (t < s.time.end)
    assert behind.sum() > 10
    return upper.max() / theory, lower.max() / theory, upper[behind].mean() / theory


@pytest.mark.slow
@pytest.mark.parametrize("dx", [0.04, 0.02])
def test_accurate_piston_front_does_not_ring(cpu, dx):
    # measured with the two-sweep preset, 2026-12-15: dx 0.04 1.03/1.03, dx 0.02 1.03/1.04; the
    # one-sweep preset at C = 0.4, 2026-12-21: 1.016/1.014 and 1.015/1.020 (the seed's scheme: 2.9
    # and 5.7 at dx 0.01)
    peak_upper, peak_lower, plateau = piston_front(dx, velocity=3.0)
    assert peak_upper <= 1.10 and peak_lower <= 1.10
    assert plateau == pytest.approx(1.0, abs=0.02)


@pytest.mark.slow
def test_accurate_plate_impact_neither_rings_nor_sags(cpu):
    s = scene.load("plate2d", [ACCURATE, "resolution.dx=0.04", "time.end=0.002"])
    t, p = run_probes(Simulation(s), s.time.end)
    check = series.acoustic_check(t, p[:, [pr.name for pr in s.probes].index("P2")], s.fluid.rho0, s.c0,
                                  s.plate.velocity, s.plate.width / 2)
    assert check.overshoot <= 1.10  # measured 1.065 (two sweeps 1.037); the seed's scheme 1.465
    assert check.ratio == pytest.approx(1.0, abs=0.07)  # measured 0.943 (two sweeps 0.952); the seed's 0.875


@pytest.mark.slow
def test_accurate_still_tank_stays_hydrostatic(cpu):
    """1 s of a still tank with the accurate preset (no Shepard filter, no artificial viscosity):
    the probes within 1 % of rho0 g (H - z) over the last 0.3 s and the surface within 0.1 dx."""
    check_still_tank()


def check_still_tank(extra=()):
    """The still tank's check above, with `extra` overrides after the preset's."""
    s = scene.load("hydrostatic2d", [ACCURATE, "time.end=1.0", *extra])
    sim = Simulation(s)
    x0 = sim.frame()["position"]
    surface = x0[:, -1] > s.tank.water_depth - s.resolution.dx
    t, p = run_probes(sim, s.time.end)
    late = t > 0.7
    for k, probe in enumerate(s.probes):
        expected = s.fluid.rho0 * s.fluid.gravity * (s.tank.water_depth - probe.position[-1])
        assert p[late, k].mean() == pytest.approx(expected, rel=0.01), probe.name
    drift = np.abs(sim.frame()["position"][surface, -1] - x0[surface, -1]).max()
    assert drift < 0.1 * s.resolution.dx
