"""Hard cases: each scene variant of taichi_sph.hard_cases runs to its end at dx = 0.04.

These are the cases of the README's "Hard cases" table (`taichi-sph hard-cases`), at coarse
resolution. Two more live in test_robustness.py: f32 against f64 on the P2 peak, and the
still tank while the plate falls towards it from 0.2 m (at dx = 0.04 the seed's 0.1 m start
is already within 2h of the water).
"""

import subprocess
import sys

import h5py
import numpy as np
import pytest
from conftest import ROOT

from taichi_sph.io import runner
from taichi_sph.studies.hard_cases import CASES

COARSE = 0.04


def run(name):
    outcome = CASES[name].run(COARSE)
    assert outcome.status == "complete", outcome.status
    return outcome.metrics


@pytest.mark.parametrize("name", ["c0-1480", "v7-aeration-1.6", "verlet-c0.3-v7-aeration-1.6"])
def test_impact_runs_through_and_its_acoustic_plateau_holds(cpu, name):
    m = run(name)
    assert m["acoustic_ratio"] == pytest.approx(1.0, abs=0.10)
    assert m["overshoot"] < 1.8  # ringing bounded, as for the seed's case


def test_the_riemann_wall_runs_through_the_hardest_impact_without_ringing(cpu):
    m = run("riemann-wall-v7-aeration-1.6")
    # the seed's mirror rings at 1.49 here; at dx = 0.04 the first layer's response after
    # contact is 4x as long as at the seed's 0.01, so the window's mean is low (0.73; 0.87 at 0.01)
    assert m["overshoot"] < 1.25
    assert m["acoustic_ratio"] > 0.65


def test_no_water_passes_through_a_thin_plate(cpu):
    m = run("thin-plate-submerged")
    assert m["crossings"] == 0
    assert m["particles_on_top"] >= 4  # water still rests on the top face at the end
    assert m["bottom_wet_fraction"] == 1.0


def test_splash_leaving_the_domain_is_retired_and_counted(cpu, tmp_path):
    s = CASES["splash-retired"].load(COARSE)
    out = tmp_path / "splash.h5"
    summary = runner.run(s, out, progress=False)
    assert summary.status == "complete" and summary.retired > 0
    with h5py.File(out, "r") as f:
        assert f.attrs["retired"] == summary.retired
        frames = [f["frames"][k] for k in sorted(f["frames"])]
        counts = [int(g.attrs["retired"]) for g in frames]
        assert counts[0] == 0 and counts[-1] == summary.retired and counts == sorted(counts)
        last = frames[-1]
        active = last["active"][...].astype(bool)
        assert np.sum(~active) == summary.retired
        z = last["position"][...][:, 1]
        assert np.all(z[active] <= s.tank.height) and np.all(np.isfinite(last["pressure"][...]))


def test_still_tank_for_two_seconds(cpu):
    # The bounds the README states: free surface within 0.1 dx of where it started, speeds
    # under 0.5 % of sqrt(g H), probe pressures within 10 % of rho0 g (H - z), every particle
    # inside the walls
    m = run("still-tank-2s")
    assert m["inside_walls"] == 1.0
    assert m["surface_drift_dx"] < 0.1
    assert m["max_speed_over_sqrt_gh"] < 0.005
    assert abs(m["worst_pressure_error"]) < 0.10


@pytest.mark.quick
def test_unknown_hard_case_is_refused():
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "hard-cases", "--only", "bogus"], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--only bogus: unknown case" in proc.stderr and "c0-1480" in proc.stderr
