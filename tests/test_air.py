"""The air phase (sph/air.py) and the gas piston (analysis/gas_piston.py).

Measured on an AMD EPYC (family 26) KVM guest, cpu, f32, 2026-12-21, gaspiston2d at dx = 0.02 m
(K = 1 m, D = 0.3 m): the peak air pressure -0.36, -0.38, -0.54, -1.11 % from the theory at
S = 0.5, 1, 3, 5, and its time +0.85, +0.21, +0.13, +0.17 %. The tests hold the peak to 2 % and
its time to 2 % at S = 1 and 3 (the suite's two impact numbers), about four times the measured
error; a run that misses the theory's physics (no air, a wrong adiabatic exponent: S = 1 with
gamma = 1 peaks at 2.2 p0 against 3.57) is far outside it.
"""

import json
import math

import numpy as np
import pytest
from conftest import SCENES

from taichi_sph import cli
from taichi_sph.analysis import gas_piston
from taichi_sph.config import scene
from taichi_sph.errors import SceneError
from taichi_sph.io.hdf5 import read_run
from taichi_sph.sph import air, solver

P0 = 101325.0


# -- the theory --------------------------------------------------------------------------


@pytest.mark.quick
@pytest.mark.parametrize("s,expected", [(1.0, 3.57), (3.0, 9.84)])
def test_gas_piston_peak_matches_the_published_values(s, expected):
    assert gas_piston.peak_ratio(s) == pytest.approx(expected, abs=0.005)


def test_gas_piston_peak_time_matches_a_quadrature_of_the_energy_integral():
    """t_peak = integral over x from x_min to D of dx / |x'|, |x'| from the energy integral of Eq. 15.1
    (an independent route to the same time; the singularity at x_min removed by x = x_min + u^2)."""
    rho, k, v, d, gamma = 1000.0, 1.0, 5.5, 0.3, 1.4
    theory = gas_piston.theory(rho, k, v, P0, d, gamma)
    x_min = d * theory.peak_ratio ** (-1 / gamma)

    def speed(x):  # |x'|^2 = V^2 - 2 / (rho K) * p0 [D^gamma (x^(1-gamma) - D^(1-gamma)) / (gamma - 1) - (D - x)]
        work = P0 * (d ** gamma * (x ** (1 - gamma) - d ** (1 - gamma)) / (gamma - 1) - (d - x))
        return np.sqrt(np.maximum(v ** 2 - 2 * work / (rho * k), 0.0))

    u = np.linspace(0.0, math.sqrt(d - x_min), 200001)[1:]
    x = x_min + u ** 2
    f = 2 * u / speed(x)
    t = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(u)))
    assert theory.peak_time_s == pytest.approx(t, rel=2e-3)


def test_gas_piston_theory_refuses_non_physical_input():
    with pytest.raises(ValueError, match="layer"):
        gas_piston.theory(1000.0, 1.0, 5.0, P0, -0.1)


# -- the phases' equations ---------------------------------------------------------------


@pytest.mark.quick
def test_air_equation_of_state_and_its_inverse():
    assert air.air_sound_speed(1.2, P0, 1.4) == pytest.approx(343.8, abs=0.1)
    assert air.air_pressure_np(1.2, 1.2, P0, 1.4) == 0.0
    # adiabatic: twice the density is 2^1.4 p0 absolute
    assert air.air_pressure_np(2.4, 1.2, P0, 1.4) == pytest.approx(P0 * (2 ** 1.4 - 1))
    p = np.array([-5e4, 0.0, 2e5, 1e6])
    assert air.air_pressure_np(air.air_density_np(p, 1.2, P0, 1.4), 1.2, P0, 1.4) == pytest.approx(p)


@pytest.mark.quick
def test_interface_riemann_state_is_the_soft_phase_pressure_and_the_stiff_phase_velocity():
    z_w, z_a = 1000.0 * 1480.0, 1.2 * 343.8
    p_star = air.interface_pressure_np(5e4, 2e3, z_w, z_a)  # water at 0.5 bar against air at 20 mbar
    assert p_star == pytest.approx(2e3, rel=0.1)
    assert p_star == air.interface_pressure_np(2e3, 5e4, z_a, z_w)  # symmetric in the pair
    u_star = air.interface_velocity_np([0.0, -4.0], [0.0, 0.0], z_w, z_a)
    assert u_star[1] == pytest.approx(-4.0, rel=1e-3)
    # equal impedances give the mean, the single-phase pair's (p_i + p_j) / 2
    assert air.interface_pressure_np(3.0, 5.0, 7.0, 7.0) == 4.0


# -- the scene keys ----------------------------------------------------------------------


@pytest.mark.quick
def test_the_air_local_sound_speed_is_the_adiabatic_one_and_its_twin(cpu):
    """c_a(rho) = sqrt(gamma (p0 + p) / rho), the interface's impedance rho c and the limiter's
    cap at each particle's density (docs/physics.md §15.2); the kernels' against the numpy twin."""
    import taichi as ti

    rho = np.array([0.6, 1.2, 2.4, 3.0], dtype=np.float32)
    c = air.air_local_sound_speed_np(rho, 1.2, P0, 1.4)
    assert c[1] == pytest.approx(air.air_sound_speed(1.2, P0, 1.4))
    assert c == pytest.approx(np.sqrt(1.4 * (P0 + air.air_pressure_np(rho, 1.2, P0, 1.4)) / rho))
    sim = solver.Simulation(load_air("plate2d_air", "resolution.dx=0.02"))

    @ti.kernel
    def local_c(phase: ti.template(), rho: ti.types.ndarray(), out: ti.types.ndarray()):
        for q in range(rho.shape[0]):
            out[q] = phase.air_local_sound_speed(rho[q])

    out = np.zeros_like(rho)
    local_c(sim.phases, rho, out)
    assert out == pytest.approx(c, rel=1e-6)


def load_air(name, *overrides):
    return scene.load(SCENES / f"{name}.toml", list(overrides))


def test_scenes_without_air_have_no_air_phase():
    s = scene.load(SCENES / "plate2d.toml")
    assert s.air is None and s.n_fluid == s.n_water
    assert scene.load(SCENES / "plate2d_air.toml", ["air.model=none"]).air is None


def test_gas_piston_scene_reaches_its_three_values():
    s = load_air("gaspiston2d", "tank.water_depth=0.8", "air.layer=0.24", "fluid.initial_speed=3")
    water, air_pos = s.fluid_lattice(), s.air_lattice()
    assert air_pos[:, -1].max() < 0.24 < water[:, -1].min()
    assert water[:, -1].max() == pytest.approx(0.24 + 0.8 - s.resolution.dx / 2)
    position, velocity, density = solver.initial_state(s)  # each body's slots, the water's then the air's
    assert np.all(velocity[: s.n_water, -1] == -3.0) and np.all(velocity[s.n_water:] == 0.0)
    assert np.all(density[s.n_water:] == pytest.approx(1.2))  # gravity off: the air at p0
    assert s.air_particle_mass == pytest.approx(1.2 * s.resolution.dx ** 2)


@pytest.mark.quick
@pytest.mark.parametrize("override,match", [
    ("air.model=bubbles", "air.model"),
    ("air.layer=-0.1", "air.layer"),
    ("air.layer=0.01", "air.layer"),
])
def test_bad_air_keys_are_refused_with_the_key_named(override, match):
    with pytest.raises(SceneError, match=match):
        load_air("gaspiston2d", override)


@pytest.mark.parametrize("overrides,match", [
    (["air.width=0.2"], "air.width"),  # narrower than the 0.25 m plate
    (["air.layer=0.055"], "misses the plate"),  # the plate top and its kernel support reach above the air
    (["plate.gap=-0.05"], "misses the plate"),  # the plate starts in the water
])
def test_an_air_region_that_misses_the_plate_is_refused(overrides, match):
    with pytest.raises(SceneError, match=match):
        load_air("plate2d_air", *overrides)


def test_bad_air_key_exits_2_naming_it(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main(["run", "gaspiston2d", "--set", "air.layer=-1", "--out", str(tmp_path / "x.h5")])
    assert stop.value.code == 2
    assert "air.layer" in capsys.readouterr().err
    assert not (tmp_path / "x.h5").exists()


# -- runs --------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("impact_number", [1.0, 3.0])
def test_gas_piston_peak_and_time_against_the_theory(tmp_path, capsys, impact_number):
    k, d = 1.0, 0.3
    v = math.sqrt(impact_number * P0 * d / (1000.0 * k))
    out = tmp_path / "gp.h5"
    assert cli.main(["run", "gaspiston2d", "--set", f"fluid.initial_speed={v}",
                     "--set", "time.end=0.06", "--out", str(out), "--quiet", "--keep-awake", "off"]) == 0
    capsys.readouterr()
    assert cli.main(["report", str(out), "--json"]) == 0
    g = json.loads(capsys.readouterr().out)["gas_piston"]
    assert g["theory_pa"] == pytest.approx((gas_piston.peak_ratio(impact_number) - 1) * P0)
    assert g["peak_pa"] == pytest.approx(g["theory_pa"], rel=0.02)
    assert g["peak_time_s"] == pytest.approx(g["theory_time_s"], rel=0.02)
    assert "error" not in g


@pytest.mark.slow
def test_still_tank_under_air_stays_hydrostatic_with_a_sharp_interface(cpu, tmp_path):
    """hydrostatic2d_air: water 0.2 m deep under 0.12 m of air, c0 = 1480 m/s, 0.05 s (9,400
    steps): the mid-depth pressure is rho0 g (H - z) within 5 % (measured +2.5 %), no air particle
    below the surface and no water particle above it, and no particle faster than 5 mm/s
    (measured 1.1 mm/s)."""
    out = tmp_path / "tank.h5"
    assert cli.main(["run", "hydrostatic2d_air", "--out", str(out), "--quiet", "--keep-awake", "off"]) == 0
    run = read_run(out)
    s = scene.load(SCENES / "hydrostatic2d_air.toml")
    late = run.time > 0.03
    expected = s.fluid.rho0 * s.fluid.gravity * (s.water_surface - s.probes[0].position[-1])
    assert run.probes["mid_depth"][late].mean() == pytest.approx(expected, rel=0.05)
    assert abs(run.probes["air"][late].mean()) < 10.0  # Pa: the atmosphere
    for k in range(len(run.frame_keys)):
        frame = run.frame(k)
        z, speed = frame["position"][:, -1], np.linalg.norm(frame["velocity"], axis=1)
        assert z[s.n_water:].min() > s.water_surface > z[:s.n_water].max()
        assert speed.max() < 5e-3


@pytest.mark.slow
def test_plate_through_air_runs_and_feels_less_than_without_air(tmp_path):
    """plate2d_air at dx = 0.02 m, c0 = 1480 m/s: through 60 mm of air the run completes and P2's
    peak falls below the single-phase impact's, the plate starting on the surface as the
    single-phase scenes do (measured 34.6 bar against 59.1 bar, rho0 c0 V (1 + 2V/c0) = 59.5 bar,
    AMD EPYC, 2026-12-21)."""
    cases = {"particles": ["air.layer=0.14", "plate.gap=0.06", "time.end=0.016"],
             "none": ["air.model=none", "plate.gap=0", "time.end=0.001"]}
    peaks = {}
    for model, overrides in cases.items():
        out = tmp_path / f"{model}.h5"
        args = ["run", "plate2d_air", "--set", "resolution.dx=0.02", "--out", str(out), "--quiet",
                "--keep-awake", "off"]
        for o in overrides:
            args += ["--set", o]
        assert cli.main(args) == 0
        run = read_run(out)
        assert run.attrs["status"] == "complete"
        peaks[model] = float(run.probes["P2"].max())
    assert peaks["none"] == pytest.approx(1000 * 1480 * 4 * (1 + 8 / 1480), rel=0.05)
    assert 0 < peaks["particles"] < 0.8 * peaks["none"]
