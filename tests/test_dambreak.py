"""The dam break: the still water's extent (tank.water_length, water_width), the surge front
against Martin & Moyce (1952) and the wall probes of Lobovsky et al.'s set-up (2014), coarse.

The two runs are coarse (dx = 0.02 m, 450 particles) and share a module fixture each; the
tolerances: the front within 10 % of Martin & Moyce at two instants, and the lowest wall
sensor's 20 ms mean within Lobovsky et al.'s band (its top widened for the coarse dx; the test's
docstring gives the measured figures). Finer runs and the goals (5 %, the experiment's band for
the raw peak) are measured in docs/dambreak.md.
"""

import math

import numpy as np
import pytest
from conftest import SCENES, use_backend

from taichi_sph import cli
from taichi_sph.analysis import dambreak, report
from taichi_sph.config import scene
from taichi_sph.errors import SceneError
from taichi_sph.io.hdf5 import read_run
from taichi_sph.io.runner import run

DAMBREAK = SCENES / "dambreak2d.toml"
COARSE = ["resolution.dx=0.02"]
# Martin & Moyce's column (a = 0.3 m, 2a high) in the same tank, as the scene file says
MARTIN_MOYCE = COARSE + ["tank.water_length=0.3", "tank.water_depth=0.6", "fluid.c0=50", "time.end=0.45"]


# --------------------------------------------------------------------------- the water's extent


@pytest.mark.quick
def test_the_water_fills_the_tank_unless_told_otherwise():
    s = scene.load(SCENES / "hydrostatic2d.toml")
    same = scene.load(SCENES / "hydrostatic2d.toml", ["tank.water_length=1.0"])
    assert not s.has_dry_floor and not same.has_dry_floor
    assert np.array_equal(s.fluid_lattice(), same.fluid_lattice())
    d = scene.load(DAMBREAK)
    x = d.fluid_lattice()
    assert d.has_dry_floor and d.lattice_counts == (60, 30)
    # the column's cells fill x = 0 ... 0.6 m and z = 0 ... 0.3 m, centred: dx/2 in from each side
    assert x[:, 0].min() == pytest.approx(0.005) and x[:, 0].max() == pytest.approx(0.595)
    assert x[:, 1].max() == pytest.approx(0.295)


def test_a_3d_water_width_leaves_dry_floor_along_y():
    s = scene.load(SCENES / "hydrostatic3d.toml", ["tank.water_length=0.5", "tank.water_width=0.3"])
    x = s.fluid_lattice()
    assert s.has_dry_floor
    assert x[:, 0].max() < 0.5 and x[:, 1].max() < 0.3 and x[:, 1].min() > 0.0


@pytest.mark.quick
@pytest.mark.parametrize("file,overrides,needles", [
    ("hydrostatic2d.toml", ["tank.water_length=1.2"], ["tank.water_length = 1.2", "tank.length = 1.0"]),
    ("hydrostatic2d.toml", ["tank.water_length=0.05"], ["tank.water_length = 0.05", "too thin", ">= 0.12"]),
    ("hydrostatic2d.toml", ["tank.water_length=0"], ["tank.water_length = 0", "> 0"]),
    ("hydrostatic2d.toml", ["tank.water_width=0.3"], ["tank.water_width = 0.3", "only 3D"]),
    ("hydrostatic3d.toml", ["tank.water_width=0.6"], ["tank.water_width = 0.6", "tank.width = 0.5"]),
    ("hydrostatic3d.toml", ["tank.water_width=0.02"], ["tank.water_width = 0.02", "too thin"]),
    # the plate spans x = 2.875 ... 3.125 m: the water's edge must be a kernel support beyond it
    ("plate2d.toml", ["tank.water_length=3.0"], ["tank.water_length = 3.0", "plate", "3.151"]),
    ("plate2d.toml", ["tank.water_length=3.14"], ["tank.water_length = 3.14", "3.151"]),
])
def test_bad_water_extents_are_refused_naming_the_key(file, overrides, needles):
    with pytest.raises(SceneError) as err:
        scene.load(SCENES / file, overrides)
    for needle in needles:
        assert needle in str(err.value)


def test_water_clear_of_the_plate_is_accepted():
    s = scene.load(SCENES / "plate2d.toml", ["tank.water_length=3.16"])
    assert s.has_dry_floor and s.fluid_lattice()[:, 0].max() < 3.16


def test_a_still_tank_with_water_length_equal_to_its_length_is_bit_for_bit_the_same(tmp_path):
    use_backend("cpu")
    base = ["resolution.dx=0.05", "time.end=0.05"]
    series = []
    for extra in ([], ["tank.water_length=1.0"]):
        out = tmp_path / f"still{len(extra)}.h5"
        run(scene.load(SCENES / "hydrostatic2d.toml", base + extra), out, progress=False)
        series.append(read_run(out))
    plain, given = series
    assert len(plain.time) > 100 and np.array_equal(plain.time, given.time)
    for name in plain.probes:
        assert np.array_equal(plain.probes[name], given.probes[name]), name
    assert plain.probes["near_floor"].max() > 1000.0  # a real hydrostatic pressure, not an empty series


# --------------------------------------------------------------------------- the analysis


def test_the_front_is_the_farthest_active_particle_of_the_wet_floor():
    # on the floor (z <= 0.02): 0.1 ... 0.4 m, then spray 0.3 m ahead; one particle above the floor
    position = np.array([[0.1, 0.005], [0.3, 0.015], [0.9, 0.05], [0.4, 0.019], [0.2, 0.01],
                         [0.7, 0.01], [0.75, 0.01]])
    assert dambreak.front_position(position, None, floor_band=0.02, max_gap=0.5) == 0.75
    assert dambreak.front_position(position, None, floor_band=0.02, max_gap=0.15) == 0.4
    active = np.array([1, 1, 1, 0, 1, 1, 1])
    assert dambreak.front_position(position, active, floor_band=0.02, max_gap=0.15) == 0.3
    assert math.isnan(dambreak.front_position(position, np.zeros(7), floor_band=0.02, max_gap=0.15))


@pytest.mark.quick
def test_front_comparison_on_both_clocks():
    """A front that follows Martin & Moyce's points exactly, first on their clock and then
    released 0.3 T earlier: the raw comparison sees the shift, the aligned one removes it."""
    reference = dambreak.load_martin_moyce()
    column = dambreak.Column(length=0.3, depth=0.6, tank_length=5.0, dx=0.01, gravity=9.81, h=0.013)
    rows = sorted((r for r in reference if r.column_width_in == 2.25), key=lambda r: r.T)
    T = np.array([0.0] + [r.T for r in rows])
    Z = np.array([1.0] + [r.Z for r in rows])
    scale = math.sqrt(2 * 9.81 / 0.3)
    for lead in (0.0, 0.3):
        front = dambreak.FrontSeries(time=(T - lead) / scale, x=Z * column.length)
        own = dambreak.compare_front(front, column, rows)
        aligned = dambreak.compare_front(front, column, rows, aligned=True)
        assert own.points and aligned.points
        assert max(abs(p.error) for p in aligned.points) < 1e-9
        assert aligned.shift == pytest.approx(lead, abs=1e-9)
        if lead:
            assert all(p.error > 0.05 for p in own.points)  # a front released early is ahead
        else:
            assert max(abs(p.error) for p in own.points) < 1e-9


def test_the_comparison_stops_where_the_front_meets_the_wall():
    column = dambreak.Column(length=0.3, depth=0.6, tank_length=0.9, dx=0.01, gravity=9.81, h=0.013)
    t = np.linspace(0.0, 0.5, 51)
    front = dambreak.FrontSeries(time=t, x=np.minimum(0.3 + 2.0 * t, 0.9 - 0.005))
    cmp = dambreak.compare_front(front, column, dambreak.load_martin_moyce())
    t_wall = (0.9 - 0.02 - 0.3) / 2.0  # at the far wall's floor band, 2 dx from it
    assert cmp.T_wall == pytest.approx(float(column.martin_moyce_time(t_wall)), rel=1e-9)
    assert cmp.points and all(p.T <= cmp.T_wall for p in cmp.points)


def test_lobovsky_table_and_the_sensor_at_a_probes_height():
    sensors = dambreak.load_lobovsky()
    assert [s.sensor for s in sensors] == [1, 2, 3, 4]
    assert [round(s.height * 1e3) for s in sensors] == [3, 15, 30, 80]
    s1 = sensors[0]
    assert s1.band() == (7500.0, 13100.0) and s1.band_name() == "2.5-97.5 %"
    assert s1.peak_mean is None and s1.time_mean is None  # not found: not invented
    t = np.linspace(0.0, 1.0, 101)
    p = np.where(t > 0.5, 10000.0 * np.exp(-(t - 0.5) * 20.0), 0.0)
    probe = dambreak.wall_probe("S1", 0.003, t, p, 0.1, sensors)
    assert probe.sensor is s1 and probe.within_band() is True
    assert probe.peak_time == pytest.approx(0.51) and probe.onset_time == pytest.approx(0.51)
    assert dambreak.wall_probe("Sx", 0.05, t, p, 0.1, sensors).sensor is None
    # the windowed peak: a 1 ms spike of 1 bar on top of the 100 mbar decay reads as the spike's
    # impulse over the window plus the decay's mean there
    t = np.linspace(0.0, 1.0, 200001)
    base = np.where(t > 0.5, 10000.0 * np.exp(-(t - 0.5) * 20.0), 0.0)
    spike = np.where((t > 0.5) & (t <= 0.501), 1.0e5, 0.0)
    probe = dambreak.wall_probe("S1", 0.003, t, base + spike, 0.1, sensors, window=0.02)
    assert probe.peak == pytest.approx(1.0e5 + 10000.0, rel=0.05) and probe.within_band() is False
    decay_mean = 10000.0 * (1 - np.exp(-20.0 * 0.02)) / (20.0 * 0.02)
    assert probe.windowed_peak == pytest.approx(decay_mean + 1.0e5 * 0.001 / 0.02, rel=0.01)
    assert probe.within_band(windowed=True) is False  # 132 mbar: above the band's 131
    probe = dambreak.wall_probe("S1", 0.003, t, base + spike, 0.1, sensors, window=0.04)
    assert probe.within_band(windowed=True) is True  # 2.5 + 6.9 = 94 mbar


def test_a_plate_run_is_no_dam_break():
    values = {"tank.length": 6.0, "tank.water_length": 3.2, "tank.water_depth": 1.0, "resolution.dx": 0.01,
              "plate.width": 0.25}
    assert dambreak.column_of(values) is None
    values.pop("plate.width")
    assert dambreak.column_of(values).length == 3.2
    values["tank.water_length"] = 6.0
    assert dambreak.column_of(values) is None


# --------------------------------------------------------------------------- coarse runs


@pytest.fixture(scope="module")
def martin_moyce_run(tmp_path_factory):
    use_backend("cpu")
    out = tmp_path_factory.mktemp("dambreak") / "martin_moyce.h5"
    run(scene.load(DAMBREAK, MARTIN_MOYCE), out, progress=False)
    return read_run(out)


@pytest.fixture(scope="module")
def lobovsky_run(tmp_path_factory):
    use_backend("cpu")
    out = tmp_path_factory.mktemp("dambreak") / "lobovsky.h5"
    run(scene.load(DAMBREAK, COARSE + ["time.end=0.6"]), out, progress=False)
    return read_run(out)


def test_coarse_front_follows_martin_and_moyce(martin_moyce_run):
    """On Martin & Moyce's clock (their records are timed from Z = 1.44, not from the release)
    the front is within 10 % of theirs at T = 1.6 and 2.55; the clock's shift is a small part
    of the run (a larger one would mean the front's start, not its timing, is wrong)."""
    d = report.dambreak_report(martin_moyce_run)
    assert d.column.is_martin_moyce and len(d.front.time) == 46
    errors = {round(p.T, 2): p.error for p in d.aligned.points}
    for T in (1.6, 2.55):
        assert abs(errors[T]) < 0.10, (T, errors)
    assert 0.0 < d.aligned.shift < 0.5
    # on the run's own clock the released column leads: its front is ahead of theirs
    assert all(p.error > 0 for p in d.comparison.points)


def test_the_wall_probe_sees_the_impact_after_the_front_arrives(lobovsky_run):
    d = report.dambreak_report(lobovsky_run)
    assert d.column.is_lobovsky and [p.name for p in d.probes] == ["S1", "S2", "S3", "S4"]
    s1 = d.probes[0]
    assert s1.sensor.sensor == 1
    assert math.isfinite(d.wall_arrival) and s1.peak_time > d.wall_arrival
    # nothing at the wall until the front is within the probe's kernel support (2 h) of it
    h = 1.3 * d.column.dx
    seen = d.front.first_reaching(d.column.tank_length - 2 * h)
    t, p = lobovsky_run.time, lobovsky_run.probes["S1"]
    assert np.all(p[t < seen - 0.01] == 0.0)
    # then an impact: far above the hydrostatic pressure of the column, rho g H
    assert s1.peak > 1000.0 * 9.81 * 0.3


S1_WINDOW = 0.020  # s
S1_BAND_TOP_FACTOR = 1.3  # the band's top widened for dx = 0.02 (measured 1.13x, below)


def test_the_lowest_sensors_20ms_mean_against_lobovsky(lobovsky_run):
    """S1 (3 mm) against Lobovsky et al.'s sensor 1 at the coarse dx CI affords (0.02 m, H/dx = 15).

    The raw peak at this dx is the water hammer of the first particle reaching the corner (1000
    mbar, 11x the experiment's median; it grows with c0: 1476 mbar at c0 = 70 m/s), so it is no
    measure of the flow (docs/dambreak.md, "The lowest sensor"). S1's largest mean over 20 ms is:
    the momentum flux of the surge into the corner (rho u^2 ~ 90 mbar at its 3 m/s), independent
    of the artificial sound speed. Measured (2026-12-21, AMD EPYC, cpu f32, commit 7019555's
    solver, `taichi-sph run dambreak2d --set resolution.dx=DX --set time.end=0.6` then
    `taichi-sph report F.h5 --window 20`): 148 mbar at dx = 0.02 (149 with c0 = 70 m/s), 1.13x
    the top of the experiment's 2.5-97.5 % band (75-131 mbar, median 91.4); 103 mbar, inside the
    band, at dx = 0.01. The test asks for the band, its top widened by 1.3x for this dx
    (75 ... 170 mbar); a wall pressure off by half, or twice the surge's momentum flux, fails."""
    d = report.dambreak_report(lobovsky_run, window=S1_WINDOW)
    s1 = d.probes[0]
    low, high = s1.sensor.band()
    assert (low, high) == pytest.approx((7500.0, 13100.0))  # Pa: the shipped table's band
    mean = s1.windowed_peak
    assert low <= mean <= S1_BAND_TOP_FACTOR * high, f"S1's {S1_WINDOW * 1e3:g} ms mean: {mean / 100:.1f} mbar"
    assert s1.windowed_peak_time > d.wall_arrival - S1_WINDOW / 2  # the surge's, not something before it


def test_report_command_gives_the_dam_break(lobovsky_run, capsys):
    cli.main(["report", str(lobovsky_run.path)])
    text = capsys.readouterr().out
    assert "dam break: column a = 0.6 m long, H = 0.3 m high" in text
    assert "front at the far wall" in text and "Lobovsky et al. (2014)" in text
    for suffix in ("_front.png", "_wall.png"):
        figure = lobovsky_run.path.with_name(lobovsky_run.path.stem + suffix)
        assert figure.is_file() and figure.stat().st_size > 10_000
    cli.main(["report", str(lobovsky_run.path), "--json"])
    import json
    data = json.loads(capsys.readouterr().out)["dam_break"]
    assert [p["probe"] for p in data["wall_probes"]] == ["S1", "S2", "S3", "S4"]
    assert data["wall_probes"][0]["experiment_band_pa"] == [7500.0, 13100.0]
    assert "mean over" not in text and data["wall_probes"][0]["window_s"] == 0.0
    # --window: each wall probe's largest mean over that time, at most its peak
    cli.main(["report", str(lobovsky_run.path), "--window", "2", "--json"])
    probes = json.loads(capsys.readouterr().out)["dam_break"]["wall_probes"]
    s1 = probes[0]
    assert s1["window_s"] == pytest.approx(2e-3)
    assert 0 < s1["windowed_peak_pa"] < s1["peak_pa"]
    assert abs(s1["windowed_peak_time_s"] - s1["peak_time_s"]) < 2e-3
    cli.main(["report", str(lobovsky_run.path), "--window", "2"])
    assert "mean over 2 ms (mbar)" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_:
        cli.main(["report", str(lobovsky_run.path), "--window", "-1"])
    assert exit_.value.code == 2
    assert "--window -1.0: expected a duration in milliseconds" in capsys.readouterr().err


def test_the_dam_breaks_tables_are_read_as_the_studies_tables_are(tmp_path, monkeypatch):
    """One reader (analysis/reference_tables.py): $TAICHI_SPH_REFERENCE_DIR moves the dam break's
    tables with the seed's, and a missing table names the variable."""
    import shutil

    from taichi_sph.analysis import reference_tables as reference
    from taichi_sph.analysis import reference_tables as tables
    from taichi_sph.errors import ReferenceDataError

    shipped = dambreak.load_lobovsky()
    monkeypatch.setenv(tables.REFERENCE_ENV, str(tmp_path))
    assert reference.reference_dir() == tmp_path
    with pytest.raises(ReferenceDataError, match=f"lobovsky_2014.csv: cannot be read.*{tables.REFERENCE_ENV}"):
        dambreak.load_lobovsky()
    shutil.copy(tables.SHIPPED_DIR / dambreak.LOBOVSKY_CSV, tmp_path)
    shutil.copy(tables.SHIPPED_DIR / dambreak.MARTIN_MOYCE_CSV, tmp_path)
    assert dambreak.load_lobovsky() == shipped and len(dambreak.load_martin_moyce()) > 10
