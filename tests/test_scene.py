"""Tests of taichi_sph.config.scene: the shipped scenes, Brennen's sound speed, --set overrides, and
the refusal of bad input with a SceneError that names the key (and the bad value)."""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from taichi_sph.config import scene
from taichi_sph.config.scene import SceneError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "scenes"
PLATE2D = SCENES / "plate2d.toml"
HYDRO2D = SCENES / "hydrostatic2d.toml"
PISTON2D = SCENES / "piston2d.toml"


def plate_raw() -> dict:
    with open(PLATE2D, "rb") as fh:
        return tomllib.load(fh)


# --------------------------------------------------------------------------- shipped scenes


@pytest.mark.quick
@pytest.mark.parametrize("path", [PLATE2D, HYDRO2D, PISTON2D], ids=lambda p: p.stem)
def test_shipped_scenes_load(path):
    s = scene.load(path)
    assert s.info.name == path.stem
    assert s.dim == 2
    assert s.source == str(path)
    assert s.text == path.read_text()
    assert s.n_fluid == math.prod(s.lattice_counts) > 0
    assert s.acoustic_dt > 0


@pytest.mark.quick
def test_plate2d_derived():
    s = scene.load(PLATE2D)
    assert s.lattice_counts == (600, 100)
    assert s.n_fluid == 60000
    assert s.h == pytest.approx(0.013)
    assert s.particle_mass == pytest.approx(1000.0 * 0.01 ** 2)
    assert s.particle_mass == pytest.approx(0.1)
    assert s.c0 == 350.0
    assert s.acoustic_dt == pytest.approx(s.time.cfl * 0.013 / 350.0) and s.time.cfl == 0.1
    assert s.plate is not None
    assert s.plate.width == 0.25 and s.plate.thickness == 0.012
    assert s.plate_centre == (3.0,)
    assert s.plate_half_size == pytest.approx((0.125, 0.006))
    assert s.plate_bottom0 == pytest.approx(1.0)
    assert s.plate_velocity(0.01) == 4.0
    assert s.plate_bottom(0.01) == pytest.approx(1.0 - 0.04)
    assert s.velocity_table is None
    names = [p.name for p in s.probes]
    assert names == ["P1", "P2", "P3"]
    assert all(p.on_plate for p in s.probes)
    assert [p.position for p in s.probes] == [(-0.1,), (0.0,), (0.1,)]
    d = s.derived()
    assert d["n_fluid"] == 60000 and d["support_radius"] == pytest.approx(0.026)
    lattice = s.fluid_lattice()
    assert lattice.shape == (60000, 2)
    assert lattice[0] == pytest.approx((0.005, 0.005))
    assert lattice[1] == pytest.approx((0.015, 0.005))  # x fastest


def test_hydrostatic2d_has_no_plate():
    s = scene.load(HYDRO2D)
    assert s.plate is None
    assert s.plate_velocity(0.5) == 0.0
    assert s.boundary.ghost_pressure == "hydrostatic"
    assert s.c0 == 40.0
    assert s.lattice_counts == (50, 25)
    assert [p.name for p in s.probes] == ["mid_depth", "near_floor"]
    assert not any(p.on_plate for p in s.probes)
    assert not any(k.startswith("plate.") for k in s.flat())


def test_piston2d_plate_spans_tank():
    s = scene.load(PISTON2D)
    assert s.plate is not None
    assert s.plate.width == s.tank.length == 0.4
    assert s.fluid.gravity == 0.0
    assert s.plate_centre == (0.2,)


def test_plate_map_offsets_hold_the_named_probes():
    s = scene.load(PLATE2D)
    (x,) = s.plate_map_offsets()
    assert len(x) == 25 and x[0] == pytest.approx(-0.12) and x[-1] == pytest.approx(0.12)
    for probe in s.probes:  # P1, P2, P3 are map points
        assert np.min(np.abs(x - probe.position[0])) < 1e-12


def test_plate_map_needs_a_plate():
    with pytest.raises(SceneError, match="output.plate_map.*no \\[plate\\]"):
        scene.load(HYDRO2D, ["output.plate_map=[5]"])


def test_submerged_plate_displaces_the_lattice():
    s = scene.load(PLATE2D, ["resolution.dx=0.04", "plate.gap=-0.2"])
    x = s.fluid_lattice()
    assert s.n_fluid == len(x) < 150 * 25
    bottom, top = s.plate_bottom0, s.plate_bottom0 + s.plate.thickness
    over = np.abs(x[:, 0] - s.plate_centre[0]) < s.plate_half_size[0] + 0.02
    assert not np.any(over & (x[:, 1] > bottom - 0.02) & (x[:, 1] < top + 0.02))


def test_defaults_fill_optional_sections():
    s = scene.load(PLATE2D)
    assert s.boundary.ghost_pressure == "copy"
    assert s.limits.max_density_deviation == 0.3
    assert s.fluid.gamma == 7.0
    assert s.fluid.mixture_pressure == 1.156e5


# --------------------------------------------------------------------------- Brennen


def brennen_by_hand(alpha, p, k=1.0, rho_l=1000.0, rho_g=1.2):
    """1/c^2 = alpha/(k p) * (rho_l (1 - alpha) + rho_g alpha), solved for c."""
    inv_c2 = alpha / (k * p) * (rho_l * (1.0 - alpha) + rho_g * alpha)
    return 1.0 / math.sqrt(inv_c2)


@pytest.mark.quick
@pytest.mark.parametrize("alpha, rough", [(0.0078, 114.0), (0.0102, 100.0), (0.016, 80.0)])
def test_brennen_atmospheric(alpha, rough):
    c = scene.brennen_sound_speed(alpha, 101325.0, 1.0, 1000.0, 1.2)
    assert c == pytest.approx(brennen_by_hand(alpha, 101325.0), rel=1e-12)
    assert abs(c - rough) < 1.5
    assert scene.brennen_sound_speed(alpha, 101325.0) == c  # the defaults are k=1, 1000, 1.2


@pytest.mark.parametrize("alpha, seed", [(0.0078, 122.0), (0.0102, 107.0), (0.016, 86.0)])
def test_brennen_scene_pressure_gives_seed_values(alpha, seed):
    c = scene.brennen_sound_speed(alpha, 1.156e5)
    assert c == pytest.approx(brennen_by_hand(alpha, 1.156e5), rel=1e-12)
    assert abs(c - seed) < 1.5
    s = scene.load(PLATE2D, [f"fluid.aeration={alpha}", 'fluid.c0="brennen"'])
    assert s.fluid.c0 == "brennen"
    assert s.c0 == pytest.approx(c)
    assert abs(s.c0 - seed) < 1.5


def test_brennen_polytropic_k_scales_c_squared():
    c1 = scene.brennen_sound_speed(0.01, 1e5, 1.0)
    c14 = scene.brennen_sound_speed(0.01, 1e5, 1.4)
    assert c14 / c1 == pytest.approx(math.sqrt(1.4))


def test_brennen_at_zero_aeration_is_water():
    assert math.isinf(scene.brennen_sound_speed(0.0, 1e5))
    s = scene.load(PLATE2D, ["fluid.c0=brennen", "fluid.aeration=0"])  # bare word -> string
    assert s.fluid.c0 == "brennen"
    assert s.c0 == 1480.0
    s = scene.load(PLATE2D, ['fluid.c0="brennen"', "fluid.water_sound_speed=1500"])
    assert s.c0 == 1500.0


# --------------------------------------------------------------------------- overrides


@pytest.mark.quick
def test_overrides_take_effect():
    s = scene.load(PLATE2D, ["plate.velocity=5", "fluid.aeration=0.0078", "fluid.c0=1480", "resolution.dx=0.02"])
    assert s.plate.velocity == 5.0 and isinstance(s.plate.velocity, float)  # int accepted for a float
    assert s.plate_velocity(0.0) == 5.0
    assert s.fluid.aeration == 0.0078
    assert s.fluid.c0 == 1480.0 and isinstance(s.fluid.c0, float)
    assert s.c0 == 1480.0
    assert s.resolution.dx == 0.02
    assert s.lattice_counts == (300, 50)
    assert s.n_fluid == 15000
    assert s.h == pytest.approx(0.026)
    assert s.particle_mass == pytest.approx(0.4)
    assert s.flat()["plate.velocity"] == 5.0
    # the file itself is untouched by the overrides
    assert scene.load(PLATE2D).plate.velocity == 4.0


def test_override_later_wins_and_int_key_accepts_integral():
    s = scene.load(PLATE2D, ["plate.velocity=5", "plate.velocity=7.0"])
    assert s.plate.velocity == 7.0
    s = scene.load(PLATE2D, ["time.shepard_every=0"])
    assert s.time.shepard_every == 0 and isinstance(s.time.shepard_every, int)


def test_parse_override():
    assert scene.parse_override("plate.velocity=5") == ("plate", "velocity", 5)
    assert scene.parse_override(" fluid.c0 = 1480.5 ") == ("fluid", "c0", 1480.5)
    assert scene.parse_override("boundary.ghost_pressure=copy") == ("boundary", "ghost_pressure", "copy")
    assert scene.parse_override('scene.name="a=b"') == ("scene", "name", "a=b")
    assert scene.parse_override("plate.centre=[1, 2]") == ("plate", "centre", [1, 2])
    with pytest.raises(SceneError, match="plate.velocity5"):
        scene.parse_override("plate.velocity5")
    with pytest.raises(SceneError, match="one dot"):
        scene.parse_override("velocity=5")
    with pytest.raises(SceneError, match="one dot"):
        scene.parse_override("a.b.c=5")


def test_velocity_table(tmp_path):
    (tmp_path / "v.csv").write_text("time_s,velocity_ms\n# comment\n0,0\n0.01,4\n0.02,4\n")
    raw = plate_raw()
    raw["plate"]["velocity_table"] = "v.csv"
    s = scene.from_dict(raw, base_dir=tmp_path)
    assert s.velocity_table is not None
    assert s.plate_velocity(0.005) == pytest.approx(2.0)
    assert s.plate_velocity(1.0) == pytest.approx(4.0)  # constant beyond the end
    assert s.plate_bottom(0.02) == pytest.approx(1.0 - (0.02 + 0.04))


# --------------------------------------------------------------------------- bad input

# (id, overrides, expected substrings in the message); each built from plate2d.toml.
BAD_OVERRIDES = [
    ("unknown-key", ["plate.colour=red"], ["plate.colour"]),
    ("unknown-section", ["solver.colour=1"], ["solver"]),
    ("dx-string", ["resolution.dx=abc"], ["resolution.dx", "'abc'"]),
    ("dx-quoted-string", ['resolution.dx="0.01"'], ["resolution.dx", "'0.01'"]),
    ("int-key-bool", ["time.shepard_every=true"], ["time.shepard_every", "True"]),
    ("int-key-fraction", ["time.shepard_every=2.5"], ["time.shepard_every", "2.5"]),
    ("float-key-list", ["plate.velocity=[1, 2]"], ["plate.velocity", "[1, 2]"]),
    ("float-key-bool", ["fluid.gamma=false"], ["fluid.gamma", "False"]),
    ("end-nan", ["time.end=nan"], ["time.end", "nan"]),
    ("end-inf", ["time.end=inf"], ["time.end", "inf"]),
    ("viscosity-minus-inf", ["fluid.viscosity=-inf"], ["fluid.viscosity", "-inf"]),
    ("delta-sph-negative", ["fluid.delta_sph=-0.1"], ["fluid.delta_sph", "-0.1"]),
    ("skin-negative", ["resolution.skin_over_dx=-0.1"], ["resolution.skin_over_dx", "-0.1"]),
    ("dx-zero", ["resolution.dx=0"], ["resolution.dx", "0"]),
    ("dx-negative", ["resolution.dx=-0.01"], ["resolution.dx", "-0.01"]),
    ("dx-too-coarse", ["resolution.dx=0.3"], ["resolution.dx", "0.3"]),
    ("c0-zero", ["fluid.c0=0"], ["fluid.c0", "0"]),
    ("c0-negative", ["fluid.c0=-350"], ["fluid.c0", "-350"]),
    ("c0-other-word", ["fluid.c0=fast"], ["fluid.c0", "'fast'"]),
    ("c0-nan", ["fluid.c0=nan"], ["fluid.c0", "nan"]),
    ("aeration-negative", ["fluid.aeration=-0.01"], ["fluid.aeration", "-0.01"]),
    ("aeration-0.3", ["fluid.aeration=0.3"], ["fluid.aeration", "0.3"]),
    ("h_over_dx-low", ["resolution.h_over_dx=0.9"], ["resolution.h_over_dx", "0.9"]),
    ("h_over_dx-high", ["resolution.h_over_dx=2.6"], ["resolution.h_over_dx", "2.6"]),
    ("plate-outside-tank", ["plate.centre=[5.95]"], ["plate.centre", "5.95"]),
    ("plate-outside-left", ["plate.centre=[-1.0]"], ["plate.centre", "-1"]),
    ("plate-centre-wrong-length", ["plate.centre=[3.0, 0.5]"], ["plate.centre", "3.0, 0.5"]),
    ("plate-too-high", ["plate.gap=0.3"], ["plate.gap", "0.3"]),
    ("plate-submerged-to-the-floor", ["plate.gap=-0.99"], ["plate.gap", "-0.99", "above the floor"]),
    ("plate-map-wrong-length", ["output.plate_map=[25, 25]"], ["output.plate_map", "expected 1 count"]),
    ("plate-map-fraction", ["output.plate_map=[2.5]"], ["output.plate_map", "positive integers"]),
    ("plate-map-zero", ["output.plate_map=[0]"], ["output.plate_map", "positive integers"]),
    ("plate-map-every-zero", ["output.plate_map_every=0"], ["output.plate_map_every", "0"]),
    ("plate-depth-in-2d", ["plate.depth=0.1"], ["plate.depth", "0.1"]),
    ("plate-negative-velocity", ["plate.velocity=-4"], ["plate.velocity", "-4"]),
    ("tank-width-in-2d", ["tank.width=1.0"], ["tank.width", "1.0"]),
    ("tank-width-missing-3d", ["scene.dim=3"], ["tank.width", "missing"]),
    ("dim-not-choice", ["scene.dim=4"], ["scene.dim", "4"]),
    ("water-depth-at-height", ["tank.water_depth=1.3"], ["tank.water_depth", "1.3"]),
    ("water-depth-above-height", ["tank.water_depth=2.0"], ["tank.water_depth", "2.0"]),
    ("ghost-pressure-choice", ["boundary.ghost_pressure=mirror"], ["boundary.ghost_pressure", "'mirror'"]),
    ("plate-ghost-velocity-choice", ["boundary.plate_ghost_velocity=wall"],
     ["boundary.plate_ghost_velocity", "'wall'", "'mirror', 'plate'"]),
    ("plate-ghost-pressure-choice", ["boundary.plate_ghost_pressure=acoustic"],
     ["boundary.plate_ghost_pressure", "'acoustic'", "'copy', 'riemann'"]),
    ("shepard-negative", ["time.shepard_every=-1"], ["time.shepard_every", "-1"]),
    ("cfl-above-one", ["time.cfl=1.5"], ["time.cfl", "1.5"]),
    ("gamma-one", ["fluid.gamma=1"], ["fluid.gamma", "1"]),
    ("min-dt-zero", ["limits.min_dt=0"], ["limits.min_dt", "0"]),
    ("probe-chunk-zero", ["output.probe_chunk=0"], ["output.probe_chunk", "0"]),
    ("scene-name-number", ["scene.name=5"], ["scene.name", "5"]),
    ("malformed-set", ["plate.velocity5"], ["plate.velocity5"]),
    ("set-no-dot", ["velocity=5"], ["velocity=5"]),
    ("missing-table-file", ["plate.velocity_table=no_such_table.csv"], ["plate.velocity_table", "no_such_table.csv"]),
]


@pytest.mark.quick
@pytest.mark.parametrize("overrides, expected", [c[1:] for c in BAD_OVERRIDES], ids=[c[0] for c in BAD_OVERRIDES])
def test_bad_override_is_refused(overrides, expected):
    with pytest.raises(SceneError) as err:
        scene.load(PLATE2D, overrides)
    msg = str(err.value)
    assert str(PLATE2D) in msg  # load() names the file
    for part in expected:
        assert part in msg, f"{part!r} not in {msg!r}"


def _del_tank_length(raw, tmp):
    del raw["tank"]["length"]
    return ["tank.length", "missing"]


def _del_time_end(raw, tmp):
    del raw["time"]["end"]
    return ["time.end", "missing"]


def _del_section(raw, tmp):
    del raw["resolution"]
    return ["[resolution]", "missing"]


def _unknown_key(raw, tmp):
    raw["fluid"]["denisty"] = 1000.0
    return ["fluid.denisty", "unknown key"]


def _unknown_section(raw, tmp):
    raw["solver"] = {"scheme": "euler"}
    return ["[solver]", "unknown section"]


def _section_not_table(raw, tmp):
    raw["time"] = 0.04
    return ["[time]", "0.04"]


def _dx_list(raw, tmp):
    raw["resolution"]["dx"] = [0.01, 0.01]
    return ["resolution.dx", "[0.01, 0.01]"]


def _dim_bool(raw, tmp):
    raw["scene"]["dim"] = True
    return ["scene.dim", "True"]


def _probe_off_face(raw, tmp):
    raw["probes"][0]["position"] = [-0.2]
    return ["probes.P1.position", "-0.2"]


def _probe_wrong_length(raw, tmp):
    raw["probes"][1]["position"] = [0.0, 0.0]
    return ["probes.P2.position", "[0.0, 0.0]"]


def _probe_duplicate(raw, tmp):
    raw["probes"][2]["name"] = "P1"
    return ["probes", "'P1'", "twice"]


def _probe_bad_name(raw, tmp):
    raw["probes"][2]["name"] = "P 3"
    return ["probes", "'P 3'"]


def _probe_missing_position(raw, tmp):
    del raw["probes"][0]["position"]
    return ["probes[0].position", "missing"]


def _probe_unknown_key(raw, tmp):
    raw["probes"][1]["colour"] = "red"
    return ["probes[1].colour", "unknown key"]


def _probe_on_plate_int(raw, tmp):
    raw["probes"][0]["on_plate"] = 1
    return ["probes[0].on_plate", "1"]


def _probe_position_nan(raw, tmp):
    raw["probes"][0]["position"] = [math.nan]
    return ["probes[0].position", "nan"]


def _probe_outside_tank(raw, tmp):
    raw["probes"].append({"name": "far", "position": [7.0, 0.5]})
    return ["probes.far.position", "7.0"]


def _probe_on_plate_no_plate(raw, tmp):
    del raw["plate"]
    return ["probes.P1.on_plate", "no [plate]"]


def _probes_not_array(raw, tmp):
    raw["probes"] = {"name": "P1", "position": [0.0]}
    return ["probes", "array"]


def _table_path(tmp, name, text):
    path = tmp / name
    if text is not None:
        path.write_text(text)
    return str(path)


def _table_empty(raw, tmp):
    p = raw["plate"]["velocity_table"] = _table_path(tmp, "empty.csv", "")
    return ["plate.velocity_table", p, "empty"]


def _table_header_only(raw, tmp):
    p = raw["plate"]["velocity_table"] = _table_path(tmp, "header.csv", "time_s,velocity_ms\n")
    return ["plate.velocity_table", p, "empty"]


def _table_not_monotonic(raw, tmp):
    p = raw["plate"]["velocity_table"] = _table_path(tmp, "back.csv", "0,4\n0.01,5\n0.005,6\n")
    return ["plate.velocity_table", p, "not increasing"]


def _table_repeated_time(raw, tmp):
    p = raw["plate"]["velocity_table"] = _table_path(tmp, "repeat.csv", "0,4\n0.01,5\n0.01,6\n")
    return ["plate.velocity_table", p, "not increasing"]


def _table_missing(raw, tmp):
    p = raw["plate"]["velocity_table"] = _table_path(tmp, "absent.csv", None)
    return ["plate.velocity_table", p, "cannot be read"]


def _table_not_numbers(raw, tmp):
    p = raw["plate"]["velocity_table"] = _table_path(tmp, "words.csv", "0,4\n0.01,fast\n")
    return ["plate.velocity_table", p]


def _table_one_column(raw, tmp):
    p = raw["plate"]["velocity_table"] = _table_path(tmp, "one.csv", "0\n0.01\n")
    return ["plate.velocity_table", p]


def _table_nan(raw, tmp):
    p = raw["plate"]["velocity_table"] = _table_path(tmp, "nan.csv", "0,4\n0.01,nan\n")
    return ["plate.velocity_table", p, "finite"]


def _plate_3d_without_depth(raw, tmp):
    raw["scene"]["dim"] = 3
    raw["tank"]["width"] = 1.0
    for p in raw["probes"]:
        p["position"] = p["position"] + [0.0]
    return ["plate.depth", "missing"]


BAD_DICTS = [
    _del_tank_length, _del_time_end, _del_section, _unknown_key, _unknown_section, _section_not_table,
    _dx_list, _dim_bool, _probe_off_face, _probe_wrong_length, _probe_duplicate, _probe_bad_name,
    _probe_missing_position, _probe_unknown_key, _probe_on_plate_int, _probe_position_nan,
    _probe_outside_tank, _probe_on_plate_no_plate, _probes_not_array, _table_empty, _table_header_only,
    _table_not_monotonic, _table_repeated_time, _table_missing, _table_not_numbers, _table_one_column,
    _table_nan, _plate_3d_without_depth,
]


# Known bug in scene.load_velocity_table: a one-column CSV passes the float parsing (r[:2] does
# not raise) and then fails on data[:, 1] with a bare IndexError, not a SceneError.
BAD_DICT_PARAMS = [pytest.param(f, id=f.__name__.lstrip("_")) for f in BAD_DICTS]


@pytest.mark.parametrize("modify", BAD_DICT_PARAMS)
def test_bad_dict_is_refused(modify, tmp_path):
    raw = plate_raw()
    expected = modify(raw, tmp_path)
    with pytest.raises(SceneError) as err:
        scene.from_dict(raw, base_dir=tmp_path)
    msg = str(err.value)
    for part in expected:
        assert part in msg, f"{part!r} not in {msg!r}"


def test_from_dict_does_not_mutate_input():
    raw = plate_raw()
    before = copy.deepcopy(raw)
    scene.from_dict(raw, ["plate.velocity=5", "boundary.ghost_pressure=hydrostatic"])
    assert raw == before


def test_valid_3d_scene_accepted():
    raw = plate_raw()
    raw["scene"]["dim"] = 3
    raw["tank"].update(length=1.0, width=0.5)
    raw["resolution"]["dx"] = 0.05
    raw["plate"].update(depth=0.25, centre=[0.5, 0.25])
    raw["probes"] = [{"name": "P2", "position": [0.0, 0.1], "on_plate": True}]
    raw["output"]["plate_map"] = [5, 3]
    s = scene.from_dict(raw)
    assert [len(o) for o in s.plate_map_offsets()] == [5, 3]
    assert s.tank_extent == (1.0, 0.5)
    assert s.lattice_counts == (20, 10, 20)
    assert s.plate_half_size == pytest.approx((0.125, 0.125, 0.006))
    assert s.fluid_lattice().shape == (4000, 3)


def test_unreadable_scene_path(tmp_path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(SceneError) as err:
        scene.load(path)
    assert str(path) in str(err.value)
    assert "cannot be read" in str(err.value)


@pytest.mark.quick
def test_invalid_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[scene]\nname = \n")
    with pytest.raises(SceneError) as err:
        scene.load(path)
    assert str(path) in str(err.value)
    assert "TOML" in str(err.value)


def test_directory_as_scene_path(tmp_path):
    with pytest.raises(SceneError) as err:
        scene.load(tmp_path)
    assert str(tmp_path) in str(err.value)


# --------------------------------------------------------------------------- command line

def test_cli_bad_override_exits_2(capsys, monkeypatch):
    from taichi_sph import cli

    monkeypatch.chdir(ROOT)
    with pytest.raises(SystemExit) as exc:
        cli.main(["run", "scenes/plate2d.toml", "--set", "resolution.dx=-1"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "resolution.dx" in err
    assert "-1" in err
    assert "Traceback" not in err
