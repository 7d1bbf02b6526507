"""Property-based tests of the scene loader (taichi_sph.config.scene) and of `--set` parsing.

Hypothesis feeds the loader malformed input and checks one property: the input either loads
into a usable `Scene`, or is refused with a `SceneError` whose message is one line and names
the key involved (`section.key`, `[section]`, `probes[i]` / `probes.<name>`, or the `--set`
text itself). Any other exception (KeyError, TypeError, OverflowError, ZeroDivisionError,
RecursionError, a ValueError that is not a SceneError, ...) fails the test.

The input:
  (a) `--set` texts applied to every shipped scene through `scene.load(path, overrides)`:
      declared and random section and key names, values of every kind (integers past 64
      bits and past Python's 4300-digit conversion limit, floats with nan, inf, -0 and
      subnormals, strings with control characters, booleans, dates, lists nested to any
      depth, inline tables), empty and garbage TOML, texts without "=" or with extra dots;
  (b) every shipped scene's parsed TOML, mutated, through `scene.from_dict`: a key or a
      section dropped, an unknown key or section added, a value replaced by a random one
      (wrong type or out of range), a section emptied or replaced by a non-table, probes of
      the wrong shape; and the same with `--set` overrides on top;
  (c) random bytes as a scene file, and random CSV text and bytes as a velocity table.

Examples per run (hypothesis `max_examples`, set on each test): 6 scenes x 250 for (a), 600 lone
`--set` texts for parse_override, 6 scenes x 250 for (b), 400 for (b) with overrides, 150 scene
files and 250 velocity tables for (c): 4,400 in all, about 10 s of CPU (hypothesis 6.173.2,
Python 3.11). `derandomize=True` and `database=None` make every run try the same examples, so
CI is reproducible; the cases that were found failing are kept below as explicit regression
tests, since a fixed seed need not draw them again. The command line end is checked by two runs
of `taichi-sph run <plate2d.toml> --set <bad>` (exit status 2, one line on stderr naming the key).
"""

from __future__ import annotations

import copy
import dataclasses
import datetime
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from taichi_sph.config import catalogue, scene
from taichi_sph.config.scene import SECTIONS, SceneError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

SCENE_NAMES = catalogue.names()
SCENE_PATHS = {name: catalogue.scene_dir() / f"{name}{catalogue.SUFFIX}" for name in SCENE_NAMES}
DECLARED = [(section, f.name) for section, cls in SECTIONS.items() for f in dataclasses.fields(cls)]
PROBE_KEYS = [f.name for f in dataclasses.fields(scene.Probe)]
INT32_MAX = 2 ** 31 - 1  # particle slots are indexed by Taichi i32 fields


def _settings(n: int):
    return settings(max_examples=n, derandomize=True, database=None, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def raw_of(name: str) -> dict:
    with open(SCENE_PATHS[name], "rb") as fh:
        return tomllib.load(fh)


# --------------------------------------------------------------------------- values

# Choices and words the loader knows, so that a random draw also reaches valid strings.
WORDS = sorted({c for cls in SECTIONS.values() for f in dataclasses.fields(cls)
                for c in (f.metadata.get("choices") or ()) if isinstance(c, str)} | {"brennen"})

scalars = st.one_of(
    st.booleans(),
    st.integers(),
    st.sampled_from([0, -1, 2 ** 63, -2 ** 63 - 1, 10 ** 400, -10 ** 400]),  # past int64, past float
    st.builds(lambda: 10 ** 5000),  # past str()'s 4300 digits (built lazily: the strategy's repr would fail)
    st.floats(),                              # nan, +-inf, -0.0, subnormals, 1e308
    st.floats(-3.0, 3.0),                     # scene-sized numbers: they reach the relations between keys
    st.floats(min_value=0.0, max_value=1e-300, exclude_min=True),
    st.text(max_size=12),
    st.sampled_from(WORDS),
    st.dates(), st.datetimes(), st.times(),
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=8,
)
positions = st.lists(st.one_of(st.floats(-2.0, 7.0), st.floats(), st.integers(), st.booleans()), max_size=4)


def toml_string(s: str) -> str:
    out = []
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ch == "\x7f":
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def to_toml(v) -> str:
    """A Python value as a TOML inline value (what a user would type after `key =`)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v) if v.bit_length() < 10000 else "9" * 5000
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, (datetime.date, datetime.time)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(to_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_string(k)} = {to_toml(x)}" for k, x in v.items()) + "}"
    raise AssertionError(v)


value_texts = st.one_of(
    values.map(to_toml),
    values.map(to_toml),
    positions.map(to_toml),
    st.text(max_size=24),                                                  # anything, TOML or not
    st.sampled_from(["", " ", "=", "[", "]", "{", "}", '"', "'", "[1,", "1 2", "true false", "0x10", "1_000",
                     "+inf", "-nan", "-0", "1e999", "1e-999", "07", "1979-05-27T07:32:00Z", "[[1], [2]]"]),
    st.integers(300, 5000).map(lambda n: "9" * n),                         # past float; past 4300 digits
    st.integers(1, 3000).map(lambda n: "[" * n + "]" * n),                 # nesting past the recursion limit
    st.tuples(values.map(to_toml), st.text(max_size=8)).map(lambda t: f"{t[0]}\n{t[1]}"),  # trailing text
)

name_texts = st.text(max_size=10)
section_keys = st.one_of(
    st.sampled_from(DECLARED),
    st.sampled_from(DECLARED),
    st.tuples(st.sampled_from(list(SECTIONS) + ["probes"]), name_texts),
    st.tuples(name_texts, name_texts),
)
override_texts = st.one_of(
    st.builds(lambda sk, v: f"{sk[0]}.{sk[1]}={v}", section_keys, value_texts),
    st.builds(lambda sk, v: f"{sk[0]}.{sk[1]}={v}", section_keys, value_texts),
    st.builds(lambda sk, v: f" {sk[0]} . {sk[1]} = {v} ", st.sampled_from(DECLARED), value_texts),
    st.builds(lambda path, v: f"{path}={v}", name_texts, value_texts),      # no dot, or several
    st.text(max_size=30),
)


# --------------------------------------------------------------------------- the property


def assert_usable(s: scene.Scene) -> None:
    """What the rest of the program takes for granted of a loaded scene."""
    assert isinstance(s, scene.Scene)
    assert s.dim in (2, 3)
    for v in (s.h, s.c0, s.acoustic_dt):
        assert math.isfinite(v) and v > 0, v
    counts = s.lattice_counts
    assert len(counts) == s.dim and all(isinstance(n, int) and n >= 1 for n in counts)
    assert math.prod(counts) <= INT32_MAX
    assert all(math.isfinite(v) and v > 0 for v in s.lattice_spacing)
    assert len(s.tank_extent) == s.dim - 1
    if s.plate is not None:
        assert len(s.plate_centre) == s.dim - 1
        assert all(math.isfinite(v) and v > 0 for v in s.plate_half_size)
        assert math.isfinite(s.plate_bottom0)
    for p in s.probes:
        assert len(p.position) == (s.dim - 1 if p.on_plate else s.dim)
        assert p.name.isidentifier()
    assert len(s.output.plate_map) in (0, s.dim - 1)
    assert s.flat()


def assert_refused_well(err: SceneError, candidates: list[str]) -> None:
    msg = str(err)
    assert "\n" not in msg and "\r" not in msg, f"message is not one line: {msg!r}"
    assert any(c in msg for c in candidates), f"none of {candidates!r} in {msg!r}"


def loads_or_names_the_key(build, candidates: list[str]) -> None:
    try:
        s = build()
    except SceneError as err:
        assert_refused_well(err, candidates)
    else:
        assert_usable(s)


def override_candidates(text: str, raw: dict) -> list[str]:
    """The names a refusal of one `--set` text may give: the text, or its section.key (or, for an
    override that brings in a section the file lacks, any key of that section)."""
    out = [repr(text)]
    if "=" in text:
        parts = text.split("=", 1)[0].strip().split(".")
        if len(parts) == 2:
            section, name = (p.strip() for p in parts)
            out.append(f"{section}.{name}")
            if section not in raw:
                out.append(f"{section}.")
    return out


# --------------------------------------------------------------------------- (a) --set texts


@pytest.mark.parametrize("name", SCENE_NAMES)
@_settings(250)
@given(overrides=st.lists(override_texts, min_size=1, max_size=3))
def test_set_overrides_load_or_name_the_key(name, overrides):
    raw = raw_of(name)
    candidates = [c for text in overrides for c in override_candidates(text, raw)]
    loads_or_names_the_key(lambda: scene.load(SCENE_PATHS[name], overrides), candidates)


@_settings(600)
@given(text=override_texts)
def test_parse_override_returns_a_triple_or_names_the_text(text):
    try:
        section, name, value = scene.parse_override(text)
    except SceneError as err:
        assert_refused_well(err, [repr(text)])
    else:
        assert isinstance(section, str) and isinstance(name, str) and section and name


# --------------------------------------------------------------------------- (b) mutated scenes


def _table(raw: dict, section: str) -> dict | None:
    """The section's table to edit, created if absent; None when a mutation replaced it."""
    table = raw.setdefault(section, {})
    return table if isinstance(table, dict) else None


@st.composite
def mutations(draw, raw: dict) -> list[str]:
    """Apply one random mutation to `raw`; return the names a refusal may give."""
    kind = draw(st.sampled_from(["drop_key", "drop_section", "unknown_key", "unknown_section", "replace",
                                 "replace", "replace", "not_a_table", "empty_section", "probe", "probes"]))
    sections = list(SECTIONS)
    if kind == "drop_key":
        present = [(s, k) for s in raw if s in SECTIONS and isinstance(raw[s], dict) for k in raw[s]]
        if not present:
            return []
        section, key = draw(st.sampled_from(present))
        del raw[section][key]
        return [f"{section}.{key}"]
    if kind == "drop_section":
        section = draw(st.sampled_from(sorted(raw)))
        del raw[section]
        return [f"[{section}]", f"{section}."]
    if kind == "unknown_key":
        section = draw(st.sampled_from(sections))
        declared = {f.name for f in dataclasses.fields(SECTIONS[section])}
        name = draw(name_texts.filter(lambda n: n not in declared))
        existed = section in raw
        table = _table(raw, section)
        if table is None:
            return []
        table[name] = draw(values)
        # a section brought in by the key may be refused for a key it lacks, once a later
        # mutation drops the unknown one again
        return [f"{section}.{name}", f"{section}.{name!r}"] + ([] if existed else [f"{section}."])
    if kind == "unknown_section":
        name = draw(name_texts.filter(lambda n: n not in SECTIONS and n != "probes"))
        raw[name] = draw(values | st.dictionaries(name_texts, values, max_size=2))
        return [f"[{name}]", f"[{name!r}]"]
    if kind == "replace":
        section, key = draw(st.sampled_from(DECLARED))
        existed = section in raw
        table = _table(raw, section)
        if table is None:
            return []
        table[key] = draw(values | positions)
        return [f"{section}.{key}"] + ([] if existed else [f"{section}."])
    if kind == "not_a_table":
        section = draw(st.sampled_from(sections))
        raw[section] = draw(values.filter(lambda v: not isinstance(v, dict)))
        return [f"[{section}]"]
    if kind == "empty_section":
        section = draw(st.sampled_from(sections))
        raw[section] = {}
        return [f"{section}."]
    if kind == "probes":
        raw["probes"] = draw(values.filter(lambda v: not isinstance(v, list)) | st.lists(values, max_size=3))
        return ["probes"]
    # one probe: a field replaced, dropped or added, or a whole new probe
    probes = raw.setdefault("probes", [])
    if not isinstance(probes, list):
        return []
    added = []
    if not probes or draw(st.booleans()):
        probes.append({})  # a new probe, so far without any of its keys
        added = [f"probes[{len(probes) - 1}]"]
    i = draw(st.integers(0, len(probes) - 1))
    probe = probes[i]
    if not isinstance(probe, dict):
        return []
    action = draw(st.sampled_from(["replace", "drop", "unknown"]))
    field = draw(st.sampled_from(PROBE_KEYS))
    if action == "replace":
        probe[field] = draw({"name": name_texts | values, "position": positions | values,
                             "on_plate": st.booleans() | values}[field])
    elif action == "drop":
        probe.pop(field, None)
    else:
        probe[draw(name_texts.filter(lambda n: n not in PROBE_KEYS))] = draw(values)
    name = probe.get("name")
    return added + [f"probes[{i}]"] + ([f"probes.{name}.", repr(name)] if isinstance(name, str) else [])


@st.composite
def mutated_scenes(draw, name: str):
    raw = raw_of(name)
    candidates = [c for _ in range(draw(st.integers(1, 3))) for c in draw(mutations(raw))]
    return raw, candidates


@pytest.mark.parametrize("name", SCENE_NAMES)
@_settings(250)
@given(data=st.data())
def test_mutated_scene_loads_or_names_the_key(name, data):
    raw, candidates = data.draw(mutated_scenes(name))
    before = copy.deepcopy(raw)
    loads_or_names_the_key(lambda: scene.from_dict(raw, base_dir=SCENE_PATHS[name].parent), candidates)
    assert raw == before  # from_dict never edits its input


@_settings(400)
@given(name=st.sampled_from(SCENE_NAMES), data=st.data(), overrides=st.lists(override_texts, max_size=2))
def test_mutated_scene_with_overrides_loads_or_names_the_key(name, data, overrides):
    raw, candidates = data.draw(mutated_scenes(name))
    candidates += [c for text in overrides for c in override_candidates(text, raw)]
    loads_or_names_the_key(lambda: scene.from_dict(raw, overrides, base_dir=SCENE_PATHS[name].parent),
                           candidates)


# --------------------------------------------------------------------------- (c) files


@pytest.fixture(scope="module")
def scratch():
    with tempfile.TemporaryDirectory() as d:
        yield Path(d)


@_settings(150)
@given(content=st.binary(max_size=200) | st.text(max_size=200).map(str.encode)
       | st.sampled_from([b"\xff\xfe[scene]", b"v = " + b"[" * 2000, b"v = " + b"9" * 5000]))
def test_random_scene_file_is_refused_naming_the_file(scratch, content):
    path = scratch / "random.toml"
    path.write_bytes(content)
    with pytest.raises(SceneError) as err:  # no [scene] section survives random bytes
        scene.load(path)
    assert_refused_well(err.value, [str(path)])


csv_rows = st.lists(st.lists(st.one_of(st.floats(-1, 1).map(repr), st.floats().map(repr), st.text(max_size=5),
                                       st.sampled_from(["", "#", "nan", "inf", "1e999", "time_s"])),
                             max_size=3), max_size=5)


@_settings(250)
@given(content=csv_rows.map(lambda rows: "\n".join(",".join(r) for r in rows).encode())
       | st.binary(max_size=100) | st.sampled_from([b"0,1\n\xff,2\n", b"0,1\x00\n0.1,2\n", b"0\n0.01\n"]))
def test_random_velocity_table_loads_or_names_the_key(scratch, content):
    path = scratch / "v.csv"
    path.write_bytes(content)
    raw = raw_of("plate2d")
    raw["plate"]["velocity_table"] = str(path)
    try:
        s = scene.from_dict(raw)
    except SceneError as err:
        assert_refused_well(err, ["plate.velocity_table"])
    else:
        assert_usable(s)
        t = s.velocity_table
        assert t is not None and len(t.time) >= 1 and all(b > a for a, b in zip(t.time, t.time[1:]))
        assert all(math.isfinite(v) for v in t.velocity)


# --------------------------------------------------------------------------- regressions

PLATE2D = SCENE_PATHS["plate2d"]

# The cases hypothesis (or reading the loader while writing the strategies) found raising
# something other than a SceneError, or a message that did not name the key or was not one
# line: (id, overrides on plate2d, substrings the message must hold).
FOUND_OVERRIDES = [
    # were an OverflowError (an integer past the float range)
    ("int-past-float", ["plate.velocity=" + "1" * 400], ["plate.velocity", "integer of about 400 digits"]),
    ("int-past-float-in-list", ["plate.centre=[" + "1" * 400 + "]"], ["plate.centre"]),
    ("int-past-float-in-counts", ["output.plate_map=[" + "1" * 400 + "]"], ["output.plate_map"]),
    # were a ValueError (Python's 4300-digit limit, inside tomllib), a RecursionError (tomllib),
    # a ValueError (open() of a path with a NUL), a ZeroDivisionError (Brennen's denominator)
    ("int-past-str-limit", ["plate.velocity=" + "9" * 5000], ["plate.velocity", "expected a number"]),
    ("nesting-past-the-stack", ["plate.velocity=" + "[" * 3000 + "]" * 3000], ["plate.velocity"]),
    ("nul-in-table-path", ['plate.velocity_table="\\u0000"'], ["plate.velocity_table"]),
    ("brennen-denominator-underflow", ["fluid.c0=brennen", "fluid.aeration=1e-300", "fluid.rho0=1e-300",
                                       "fluid.gas_density=1e-300"], ["fluid.c0", "fluid.aeration"]),
    # loaded, but not a usable scene: c0 = 0 (was refused naming fluid.c0 only), dt = inf,
    # more particles than 32-bit slots, round(inf) in lattice_counts
    ("brennen-underflow-to-zero", ["fluid.c0=brennen", "fluid.aeration=0.01", "fluid.mixture_pressure=1e-300",
                                   "fluid.polytropic_k=1e-300"], ["fluid.c0", "fluid.mixture_pressure"]),
    # a subnormal c0 (refused naming time.cfl too: its time step is infinite); once Taichi has
    # started, the process flushes subnormals to zero and the value reads as 0.0, refused as such
    ("c0-subnormal", ["fluid.c0=5e-324"], ["fluid.c0"]),
    ("dx-too-fine", ["resolution.dx=1e-6"], ["resolution.dx", "2147483647"]),
    ("dx-ratio-overflows", ["tank.length=1e300", "resolution.dx=1e-300"], ["resolution.dx"]),
    # silently took the 5 and dropped the rest
    ("trailing-toml", ["plate.velocity=5\nw = 3"], ["plate.velocity", "'5\\nw = 3'"]),
    # two-line messages, or the --set text unquoted
    ("newline-in-key", ["scene.0=\n"], ["'scene.0=\\n'", "unknown key scene.0"]),
    ("newline-in-section", ["probes.0=\n"], ["'probes.0=\\n'", "unknown section"]),
    ("space-in-section", ["0 .0="], ["'0 .0='"]),
    # messages that did not name the key the user set
    ("plate-wider-than-tank", ["tank.length=0.2"], ["tank.length", "plate.width"]),
    ("probe-off-a-narrow-plate", ["plate.width=0.1"], ["probes.P1.position", "plate.width"]),
    ("plate-top-with-coarse-dx", ["resolution.dx=0.15"], ["plate.gap", "resolution.dx", "tank.height"]),
    ("water-depth-smallest", ["tank.water_depth=0.05"], ["resolution.dx", "tank.water_depth = 0.05"]),
]


@pytest.mark.quick
@pytest.mark.parametrize("overrides, expected", [c[1:] for c in FOUND_OVERRIDES], ids=[c[0] for c in FOUND_OVERRIDES])
def test_found_override_is_refused_naming_the_key(overrides, expected):
    with pytest.raises(SceneError) as err:
        scene.load(PLATE2D, overrides)
    assert_refused_well(err.value, [str(PLATE2D)])
    for part in expected:
        assert part in str(err.value), f"{part!r} not in {str(err.value)!r}"


@pytest.mark.quick
def test_found_dicts_are_refused_naming_the_key(tmp_path):
    raw = raw_of("plate2d")
    raw["time"] = 0.04  # a section that is not a table, then overridden: was a TypeError
    with pytest.raises(SceneError, match=r"--set 'time.end=1': \[time\] must be a table"):
        scene.from_dict(raw, ["time.end=1"])

    raw = raw_of("plate2d")
    raw["\n"] = {}  # an unknown section whose name is a newline: was a two-line message
    with pytest.raises(SceneError) as err:
        scene.from_dict(raw)
    assert_refused_well(err.value, ["['\\n']: unknown section"])

    raw = raw_of("plate2d")
    raw["plate"]["velocity"] = 10 ** 5000  # its repr raises ValueError past 4300 digits
    with pytest.raises(SceneError) as err:
        scene.from_dict(raw)
    assert_refused_well(err.value, ["plate.velocity = <an integer of about 5001 digits>"])

    raw = raw_of("piston3d")
    raw["scene"]["dim"] = 2
    del raw["tank"]["width"]  # the 3D plate's depth left over: the message did not say scene.dim
    with pytest.raises(SceneError) as err:
        scene.from_dict(raw)
    assert_refused_well(err.value, ["plate.depth = 0.4"])
    assert "scene.dim" in str(err.value)

    raw = raw_of("hydrostatic2d")
    raw["tank"]["length"] = 0.4  # absolute probes now outside: the message did not say which key bounds them
    with pytest.raises(SceneError) as err:
        scene.from_dict(raw)
    assert_refused_well(err.value, ["probes."])
    assert "tank.length = 0.4" in str(err.value)


@pytest.mark.parametrize("content, expected", [
    (b"\x80[scene]\n", "UTF-8"),                            # was UnicodeDecodeError
    (b"v = " + b"9" * 5000 + b"\n", "not valid TOML"),      # was ValueError (4300-digit limit)
    (b"v = " + b"[" * 2000 + b"]" * 2000 + b"\n", "not valid TOML"),  # was RecursionError
], ids=["not-utf8", "int-past-str-limit", "nesting-past-the-stack"])
def test_found_scene_files_are_refused_naming_the_file(tmp_path, content, expected):
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    with pytest.raises(SceneError) as err:
        scene.load(path)
    assert_refused_well(err.value, [str(path)])
    assert expected in str(err.value)


def test_found_velocity_table_not_utf8_is_refused_naming_the_key(tmp_path):
    path = tmp_path / "v.csv"
    path.write_bytes(b"0,1\n\xff,2\n")  # was UnicodeDecodeError
    raw = raw_of("plate2d")
    raw["plate"]["velocity_table"] = str(path)
    with pytest.raises(SceneError) as err:
        scene.from_dict(raw)
    assert_refused_well(err.value, ["plate.velocity_table"])
    assert str(path) in str(err.value)


# --------------------------------------------------------------------------- the command line


def _taichi_sph() -> list[str]:
    script = Path(sys.executable).with_name("taichi-sph")
    return [str(script)] if script.exists() else [sys.executable, "-m", "taichi_sph"]


@pytest.mark.parametrize("bad, key", [
    ("plate.velocity=" + "1" * 400, "plate.velocity"),     # an OverflowError traceback before the fix
    ('plate.velocity_table="\\u0000"', "plate.velocity_table"),  # a ValueError traceback before the fix
], ids=["int-past-float", "nul-in-path"])
def test_cli_bad_set_exits_2_with_one_line_naming_the_key(tmp_path, bad, key):
    # The shipped file by its path: the same scene as the name plate2d, whichever way the CLI resolves names.
    proc = subprocess.run(_taichi_sph() + ["run", str(PLATE2D), "--set", bad], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120, env={**os.environ, "TI_LOG_LEVEL": "error"})
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("taichi-sph: error: ") and key in lines[0], lines[0]
    assert not (tmp_path / "renders").exists()  # refused before any output
