"""The lumped air cushion (analysis/cushion.py, docs/physics.md §17) against its two analytic
limits, its scaling, and `taichi-sph cushion` end to end. numpy only: no backend."""

import json
import math

import pytest

from taichi_sph import cli
from taichi_sph.analysis import bubbly_shock, cushion, gas_piston

P0 = 101325.0


@pytest.mark.quick
@pytest.mark.parametrize("impact_number", [1.0, 3.0])
def test_closed_rigid_cushion_is_the_gas_piston(impact_number):
    """No escape, no acoustic branch, M = rho K: Eq. 17.1-17.4 are Eq. 15.1, so the peak is
    Eq. 15.2's and its time the theory's (measured: 3e-7 and 2e-4)."""
    column, layer = 1.0, 0.3
    speed = math.sqrt(impact_number * P0 * layer / (1000.0 * column))
    theory = gas_piston.theory(1000.0, column, speed, P0, layer)
    got = cushion.solve(cushion.Cushion(width=1.0, velocity=speed, gap=layer, escape=False, acoustic=False,
                                        water_mass=1000.0 * column))
    assert got.peak_pa == pytest.approx(theory.peak_gauge_pa, rel=1e-3)
    assert got.peak_time_s == pytest.approx(theory.peak_time_s, rel=2e-3)


@pytest.mark.parametrize("aeration", [0.0, 0.016])
def test_no_room_for_a_cushion_gives_the_piston_shock(aeration):
    """A closed pocket far thinner than any cushion: the water meets the plate as a piston, and
    the peak tends to the one-dimensional shock of Eq. 16.4 (rho0 c0 V (1 + 2V/c0) in pure
    water) as the pocket thins (measured at 10 um: -1.2 % pure, -1.6 % at 1.6 %)."""
    def error(gap):
        got = cushion.solve(cushion.Cushion(width=0.25, velocity=4.0, gap=gap, aeration=aeration, escape=False))
        shock = bubbly_shock.shock_pressure(4.0, aeration, 1000.0, 1480.0, 1.2, P0, 1.0)
        return got.peak_pa / shock - 1.0
    thin, thinner = error(1e-4), error(1e-5)
    assert abs(thinner) < 0.03
    assert abs(thinner) < 0.5 * abs(thin)


def test_the_cushion_lowers_the_peak_before_contact():
    """Air at 1.2 kg/m^3 escaping past the edges: the peak comes before the water meets the plate,
    at a gap of order rho_a L / (pi rho_w) (96 um here; measured 88), far below the piston's shock."""
    c = cushion.Cushion(width=0.25, velocity=4.0, gap=0.02)
    got = cushion.solve(c)
    shock = bubbly_shock.shock_pressure(4.0, 0.0, 1000.0, 1480.0, 1.2, P0, 1.0)
    assert 0.2 * shock < got.peak_pa < 0.5 * shock
    assert got.gap_m == pytest.approx(1.2 * 0.25 / (math.pi * 1000.0), rel=0.2)
    assert got.peak_time_s > c.contact_time  # the water was pushed down ahead of the plate
    assert got.air_left < 0.1
    assert got.surface_speed == pytest.approx(4.0, rel=0.1)


def test_the_gap_at_the_peak_scales_with_the_plate_and_the_densities():
    """h at the peak ~ L rho_a / rho_w: twice the width twice the gap, twice the water's density
    half of it (measured 2.000 and 0.505); the peak itself barely moves with the width."""
    base = dict(width=0.25, velocity=4.0, gap=0.02)
    ref = cushion.solve(cushion.Cushion(**base))
    wide = cushion.solve(cushion.Cushion(**{**base, "width": 0.5}))
    dense = cushion.solve(cushion.Cushion(**base, rho_l=2000.0))
    assert wide.gap_m / ref.gap_m == pytest.approx(2.0, rel=0.02)
    assert dense.gap_m / ref.gap_m == pytest.approx(0.5, rel=0.03)
    assert wide.peak_pa == pytest.approx(ref.peak_pa, rel=0.05)


def test_more_air_in_the_water_lowers_the_peak():
    peaks = [cushion.solve(cushion.Cushion(width=0.25, velocity=4.0, gap=0.02, aeration=a)).peak_pa
             for a in (0.0, 0.0078, 0.016)]
    assert peaks[0] > peaks[1] > peaks[2] > 0


@pytest.mark.quick
@pytest.mark.parametrize("key,value", [("aeration", 0.3), ("velocity", 0.0), ("gap", -0.01), ("gamma", 1.0)])
def test_bad_constants_are_refused_by_name(key, value):
    with pytest.raises(ValueError, match=key):
        cushion.Cushion(**{**dict(width=0.25, velocity=4.0, gap=0.02), key: value})


@pytest.mark.quick
def test_cli_one_case_json(capsys):
    assert cli.main(["cushion", "plate2d_air", "--set", "plate.velocity=5", "--json"]) == 0
    (case,) = json.loads(capsys.readouterr().out)["cases"]
    direct = cushion.solve(cushion.Cushion(width=0.25, velocity=5.0, gap=0.02))
    assert case["velocity"] == 5.0 and case["aeration"] == 0.0
    assert case["peak_pa"] == pytest.approx(direct.peak_pa, rel=1e-12)
    assert case["experiment_pa"] == pytest.approx(23.66e5)
    assert case["ratio_experiment"] == pytest.approx(direct.peak_pa / 23.66e5)
    assert case["impulse_ratio_experiment"] == pytest.approx(direct.impulse_pa_s / case["experiment_impulse_pa_s"])


def test_cli_matrix(capsys):
    assert cli.main(["cushion", "--matrix", "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    cases = document["cases"]
    assert len(cases) == 12
    logs = [abs(math.log(c["ratio_experiment"])) for c in cases if c["ratio_experiment"] is not None]
    assert len(logs) == 11
    assert document["mean_abs_log_ratio"] == pytest.approx(sum(logs) / 11)


@pytest.mark.parametrize("args,named", [
    (["plate2d"], "plate.gap"),  # the single-phase scene starts the plate on the water
    (["plate3d", "--set", "plate.gap=0.02", "--set", "plate.depth=0.2"], "plate.depth"),
    (["plate2d_air", "--set", "plate.velocity=0"], "velocity"),
    # plate3d's water has a fixed c0 and no bubbles: the matrix's aerations would all be pure water
    (["plate3d", "--set", "plate.gap=0.02", "--matrix"], "fluid.aeration = 0.0078"),
    (["plate3d", "--set", "plate.gap=0.02", "--set", "fluid.aeration=0.016"], "fluid.mixture"),
])
def test_cli_refuses_what_it_cannot_model(args, named, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["cushion", *args])
    assert exc.value.code == 2
    assert named in capsys.readouterr().err


def test_validate_rows_are_the_commands_numbers():
    """validate's cushion rows (studies/validate_checks.py) read the same solution as the command."""
    from taichi_sph.studies import validate_checks

    direct = cushion.solve(cushion.Cushion(width=0.25, velocity=7.0, gap=0.02, aeration=0.016))
    assert validate_checks.cushion_measure(7.0, 0.016, "peak_bar")() == pytest.approx(direct.peak_pa / 1e5, rel=1e-12)
    assert validate_checks.cushion_measure(7.0, 0.016, "ratio")() == pytest.approx(direct.peak_pa / 4.89e5, rel=1e-9)
    assert validate_checks.cushion_measure(7.0, 0.016, "gap_um")() == pytest.approx(direct.gap_m * 1e6, rel=1e-12)
    with pytest.raises(ValueError, match="no experiment"):
        validate_checks.cushion_measure(5.0, 0.016, "ratio")()  # the experiment has no 5 m/s at 1.6 %


def test_a_square_escapes_by_four_edges():
    """Eq. 17.3-17.4 for the square plate of side L: its four edges over L are a strip's two over
    L / 2, with the square's own added mass (half the equal-area disk's, 4 / (3 pi^1.5) rho L)."""
    square = cushion.Cushion(width=0.25, velocity=4.0, gap=0.02, shape="square")
    assert square.mass == pytest.approx(0.5 * 8.0 / 3.0 * 1000.0 * (0.25 / math.sqrt(math.pi)) ** 3 / 0.25 ** 2)
    strip = cushion.Cushion(width=0.125, velocity=4.0, gap=0.02, water_mass=square.mass)
    a, b = cushion.solve(square), cushion.solve(strip)
    assert a.peak_pa == pytest.approx(b.peak_pa, rel=1e-12) and a.gap_m == pytest.approx(b.gap_m, rel=1e-12)


def test_cli_square_plate(capsys):
    assert cli.main(["cushion", "plate3d", "--set", "plate.gap=0.02", "--set", "fluid.c0=1480", "--json"]) == 0
    (case,) = json.loads(capsys.readouterr().out)["cases"]
    direct = cushion.solve(cushion.Cushion(width=0.25, velocity=4.0, gap=0.02, shape="square"))
    assert case["shape"] == "square"
    assert case["peak_pa"] == pytest.approx(direct.peak_pa, rel=1e-12)
    with pytest.raises(SystemExit) as exc:
        cli.main(["cushion", "plate3d", "--set", "plate.gap=0.02", "--shape", "strip"])
    assert exc.value.code == 2 and "--shape strip" in capsys.readouterr().err


def test_the_command_line_parser_does_not_load_taichi():
    """Taichi prints its banner on stdout when imported: `report --json` and `cushion --json` stay
    JSON only if building the parser imports no taichi (the cushion loads it when it solves)."""
    import subprocess
    import sys

    code = "import sys; from taichi_sph import cli; cli._parser(); print('taichi' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_shapes_agree():
    from taichi_sph.studies import cushion_cases

    assert cushion_cases.SHAPES == tuple(cushion.SHAPES)


def test_json_is_all_that_stdout_holds():
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "cushion", "--json"], capture_output=True, text=True,
                          check=True)
    assert json.loads(proc.stdout)["cases"][0]["shape"] == "strip"
