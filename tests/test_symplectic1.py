"""The lagged symplectic scheme (time.scheme = "symplectic1", docs/physics.md §9.6): the
symplectic predictor-corrector (Eq. 9.4) with its predictor's rates carried from the previous
step's sweep at n - 1/2 (Eq. 9.5), so one sweep over the pairs per step: the accurate preset's
scheme, at C = 0.4 (tests/test_numerics_presets.py holds the preset to its anchors).

Its ti.func against the numpy twin; the twins on an oscillator (bounded energy) and in free
fall (exact); the step's passes (one sweep); the carried rates through a checkpoint, to the bit;
the refused combination with the Shepard filter, with both keys named; the air phase (the gas
piston within 2 % of its theory). The two-sweep scheme (time.scheme = "symplectic" at C = 0.3,
the preset's until 2026-12-21) stays an option: the coarse plate, the piston's front and plateau
and the still tank hold it to the preset's tolerances here.
"""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import taichi as ti
from conftest import ROOT
from test_numerics_combinations import CASES, OPTIONS, overrides, pairwise
from test_numerics_presets import check_still_tank, piston_front
from test_physics import run_probes

from taichi_sph import cli
from taichi_sph.analysis import series
from taichi_sph.config import scene
from taichi_sph.errors import SceneError
from taichi_sph.sph import integrators
from taichi_sph.sph.solver import LAGGED_PASSES, SYMPLECTIC_PASSES, Simulation

LAGGED = ["numerics.preset=accurate", "time.scheme=symplectic1"]
COARSE_PLATE = [*LAGGED, "resolution.dx=0.04", "time.end=0.002"]
TWO_SWEEP = ["time.scheme=symplectic", "time.cfl=0.3"]  # after the preset's keys


@pytest.mark.quick
def test_the_predictor_with_carried_rates_matches_its_numpy_twin(cpu):
    rng = np.random.default_rng(5)
    n = 64
    x, u, a = (rng.normal(size=(n, 2)).astype(np.float32) for _ in range(3))
    rho = rng.normal(1000.0, 5.0, size=n).astype(np.float32)
    drho = rng.normal(0.0, 50.0, size=n).astype(np.float32)
    half = np.float32(5e-4)
    xo, uo, rhoo = np.zeros((n, 2), np.float32), np.zeros((n, 2), np.float32), np.zeros(n, np.float32)

    @ti.kernel
    def predict(x: ti.types.ndarray(), u: ti.types.ndarray(), rho: ti.types.ndarray(), a: ti.types.ndarray(),
                drho: ti.types.ndarray(), xo: ti.types.ndarray(), uo: ti.types.ndarray(),
                rhoo: ti.types.ndarray(), half: ti.f32):
        for i in range(n):
            x1, u1, rho1 = integrators.symplectic_predict(ti.Vector([x[i, 0], x[i, 1]]), ti.Vector([u[i, 0], u[i, 1]]),
                                                      rho[i], ti.Vector([a[i, 0], a[i, 1]]), drho[i], half)
            for c in ti.static(range(2)):
                xo[i, c] = x1[c]
                uo[i, c] = u1[c]
            rhoo[i] = rho1

    predict(x, u, rho, a, drho, xo, uo, rhoo, half)
    xw, uw, rhow = integrators.symplectic_predict_np(x, u, rho, a, drho, half)
    np.testing.assert_allclose(xo, xw, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(uo, uw, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(rhoo, rhow, rtol=1e-6)
    # the position's half step uses u^n only, never the carried acceleration
    np.testing.assert_array_equal(integrators.symplectic_predict_np(x, u, rho, 0 * a, drho, half)[0], xw)


def lagged_run(accel, x, u, dt, steps, rate=None):
    """`steps` steps of Eq. 9.5 through the twins for a force accel(x, u), the first one primed
    with the rates at state 0 (as Simulation.step primes a start)."""
    a = accel(x, u) if rate is None else rate
    for _ in range(steps):
        xh, uh, _ = integrators.symplectic_predict_np(x, u, 1000.0, a, 0.0, 0.5 * dt)
        a = accel(xh, uh)  # the one evaluation, at the half step: the next step's carried rate
        x, u, _ = integrators.symplectic_correct_np(x, u, 1000.0, 1000.0, a, 0.0, dt)
    return x, u


@pytest.mark.quick
def test_lagged_scheme_keeps_an_oscillators_energy_and_free_fall_exact():
    """x'' = -w^2 x: the force depends on x alone, so Eq. 9.5 is position Verlet whatever the
    carried rate, and the energy stays within about (w dt)^2 / 4 of its start over 1000 periods
    (its error swings with the phase, it does not drift: measured at most 0.00396 against
    (w dt)^2 / 4 = 0.00395); free fall from rest is exact (the carried rate is the constant g)."""
    w, dt = 2 * math.pi, 0.02  # w dt = 0.126, 50 steps a period
    x, u = 1.0, 0.0
    energies = []
    for _ in range(1000):
        x, u = lagged_run(lambda x, u: -w * w * x, x, u, dt, 50)
        energies.append(0.5 * u * u + 0.5 * w * w * x * x)
    e0 = 0.5 * w * w
    assert max(abs(e / e0 - 1) for e in energies) < (w * dt) ** 2 / 3
    g, steps = -9.81, 200
    x, u = lagged_run(lambda x, u: g, 0.0, 0.0, 1e-3, steps)
    t = steps * 1e-3
    assert abs(x - 0.5 * g * t ** 2) < 1e-12 and abs(u - g * t) < 1e-12


@pytest.mark.quick
def test_lagged_scheme_is_second_order_on_a_damped_oscillator():
    """x'' = -w^2 x - gamma x' with the damping at the predicted half-step velocity (as the
    Riemann terms are): after 10 periods the energy against the exact solution's is off by
    7.1 %, 1.8 %, 0.45 % at w dt = 0.126, 0.063, 0.031 (the two-sweep scheme 3.3 / 0.84 /
    0.21 %): a quarter for each halving."""
    w, gamma, t = 2 * math.pi, 1.0, 10.0
    wd = math.sqrt(w * w - gamma * gamma / 4)
    decay = math.exp(-gamma * t / 2)  # the exact solution from x = 1, u = 0
    x_exact = decay * (math.cos(wd * t) + gamma / (2 * wd) * math.sin(wd * t))
    u_exact = -decay * w * w / wd * math.sin(wd * t)
    exact = 0.5 * u_exact ** 2 + 0.5 * w * w * x_exact ** 2
    errors = []
    for steps in (500, 1000, 2000):
        x, u = lagged_run(lambda x, u: -w * w * x - gamma * u, 1.0, 0.0, t / steps, steps)
        errors.append(abs((0.5 * u * u + 0.5 * w * w * x * x) / exact - 1))
    assert errors[1] < 0.02
    assert 3.5 < errors[0] / errors[1] < 4.5 and 3.5 < errors[1] / errors[2] < 4.5


@pytest.mark.quick
def test_one_sweep_over_the_pairs_per_step():
    sweeps = [p for p in LAGGED_PASSES if p.startswith(("rates", "shepard"))]
    assert sweeps == ["rates2"]
    assert sum(p.startswith("rates") for p in SYMPLECTIC_PASSES) == 2


def test_the_shepard_filter_is_refused_naming_both_keys(cpu, tmp_path):
    with pytest.raises(SceneError, match=r"time\.scheme = 'symplectic1'.*time\.shepard_every = 10"):
        scene.load("plate2d", ["time.scheme=symplectic1", "resolution.dx=0.04"])  # plate2d filters every 10
    done = subprocess.run([sys.executable, "-m", "taichi_sph", "run", "plate2d", "--set", "time.scheme=symplectic1",
                           "--set", "resolution.dx=0.04", "--out", str(tmp_path / "x.h5")],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert done.returncode == 2
    last = done.stderr.strip().splitlines()[-1]
    assert "time.scheme" in last and "time.shepard_every" in last
    assert not (tmp_path / "x.h5").exists()


def test_probes_sample_the_half_step(cpu):
    s = scene.load("plate2d", COARSE_PLATE)
    sim = Simulation(s)
    starts, dts = [], []
    for _ in range(5):
        starts.append(sim.time)
        dts.append(sim.step().dt)
    t, _ = sim.take_probe_rows()
    np.testing.assert_array_equal(t, np.array(starts) + 0.5 * np.array(dts))


def test_lagged_scheme_resumes_bit_for_bit_with_its_carried_rates(cpu):
    s = scene.load("plate2d", COARSE_PLATE)
    straight = Simulation(s)
    for _ in range(40):  # through the first contact (about step 8)
        straight.step()
    want = straight.state()

    first = Simulation(s)
    for _ in range(20):
        first.step()
    saved = first.state()
    assert "velocity_prev" in saved and "density_prev" in saved  # a^{n-1/2}, (d rho/dt)^{n-1/2}
    resumed = Simulation(s)
    resumed.set_state(**saved, time=first.time, step=first.step_count)
    for _ in range(20):
        resumed.step()
    got = resumed.state()
    for key in want:
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)
    # without the carried rates the resumed step is primed from state n: a different run
    bare = Simulation(s)
    bare.set_state(saved["position"], saved["velocity"], saved["density"], saved["tag"], time=first.time,
                   step=first.step_count)
    bare.step()
    assert bare.time > first.time


def test_two_sweep_scheme_coarse_plate_impact_neither_rings_nor_sags(cpu):
    # measured 2026-12-15 at dx = 0.04: acoustic mean 0.952, overshoot 1.037; the bounds of
    # tests/test_numerics_presets.py
    s = scene.load("plate2d", [*COARSE_PLATE, *TWO_SWEEP])
    t, p = run_probes(Simulation(s), s.time.end)
    check = series.acoustic_check(t, p[:, [pr.name for pr in s.probes].index("P2")], s.fluid.rho0, s.c0,
                                  s.plate.velocity, s.plate.width / 2)
    assert check.overshoot <= 1.10
    assert check.ratio == pytest.approx(1.0, abs=0.07)


@pytest.mark.slow
@pytest.mark.parametrize("dx", [0.04, 0.02])
def test_two_sweep_scheme_piston_front_and_plateau_within_the_presets_tolerances(cpu, dx):
    peak_upper, peak_lower, plateau = piston_front(dx, velocity=3.0, extra=TWO_SWEEP)
    assert peak_upper <= 1.10 and peak_lower <= 1.10
    assert plateau == pytest.approx(1.0, abs=0.02)


@pytest.mark.slow
def test_two_sweep_scheme_still_tank_stays_hydrostatic(cpu):
    """tests/test_numerics_presets.py's still tank with the two-sweep scheme at C = 0.3: 1 s, the
    probes within 1 % of rho0 g (H - z), the surface within 0.1 dx."""
    check_still_tank(TWO_SWEEP)


@pytest.mark.slow
def test_gas_piston_with_the_air_phase(tmp_path, capsys):
    """The air phase (sph/air.py) steps with the scheme: the gas piston at S = 1 within 2 % of
    its theory's peak and time (as tests/test_air.py checks the two-sweep scheme)."""
    out = tmp_path / "gp.h5"
    assert cli.main(["run", "gaspiston2d", "--set", "time.scheme=symplectic1", "--set", "time.end=0.06",
                     "--out", str(out), "--quiet", "--keep-awake", "off"]) == 0
    capsys.readouterr()
    assert cli.main(["report", str(out), "--json"]) == 0
    g = json.loads(capsys.readouterr().out)["gas_piston"]
    assert g["peak_pa"] == pytest.approx(g["theory_pa"], rel=0.02)
    assert g["peak_time_s"] == pytest.approx(g["theory_time_s"], rel=0.02)


# every pair of the other numerics options with the lagged scheme, at the C its docs suggest
# (docs/performance.md, *Fewer sweeps for the accurate scheme*), without the Shepard filter it
# refuses; the cases and the bound of tests/test_numerics_combinations.py
OTHER_OPTIONS = {k: v for k, v in OPTIONS.items() if k != "time.scheme"}
LAGGED_COMBOS = pairwise(OTHER_OPTIONS)


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("k", range(len(LAGGED_COMBOS)))
def test_each_combination_runs_cleanly_with_the_lagged_scheme(cpu, case, k):
    name, extra = CASES[case]
    combo = dict(LAGGED_COMBOS[k], **{"time.scheme": "symplectic"})
    s = scene.load(name, [*extra, *overrides(combo), "time.scheme=symplectic1", "time.cfl=0.4",
                          "time.shepard_every=0"])
    t, p = run_probes(Simulation(s), s.time.end)  # a blow-up raises BlowUp and fails the test
    worst = np.abs(p).max() / series.acoustic_theory(s.fluid.rho0, s.c0, s.plate.velocity)
    # with no damping term at all (no diffusion, viscosity, dissipation or Riemann wall) the
    # coarse piston's front rings: measured 2026-12-21 1.479 / 1.505 at C = 0.3 / 0.4, the
    # two-sweep scheme 1.450 / 1.454, the seed's Euler at C = 0.1 without its filter 1.551
    undamped = combo["diffusion"] == () and not combo["fluid.artificial_viscosity"] and \
        not combo["fluid.riemann_dissipation"] and combo["plate"][1] == "copy" and \
        combo["boundary.tank_ghost_pressure"] == "copy"
    assert worst < (1.55 if undamped else 1.5), f"{LAGGED_COMBOS[k]}: a probe reached {worst:.2f}x theory"
