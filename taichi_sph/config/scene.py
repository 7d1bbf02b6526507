"""Scene files: TOML -> a validated, typed `Scene`.

The Scene and the quantities derived from it are config/scene_model.py's, re-exported here
(config.scene.Scene, VelocityTable, brennen_sound_speed): this module reads, coerces and checks
(config/checks.py) the values, and builds the Scene from them.

A scene is a TOML file with the sections below. Every key is declared once, in the key table
(config/keys.py), with its type, its default, its physical range and what it means; loading
refuses an unknown key, a wrong type or a non-physical value with a `SceneError` that names the
key, the value and what was expected. `--set section.key=value` overrides go through the same checks.

    [scene]       name, dim (2 or 3), description
    [tank]        length (x), width (y, 3D only), water_depth, height (top of the domain),
                  water_length, water_width (the still water's extent; default the whole floor)
    [resolution]  dx, h_over_dx, skin_over_dx, symmetry (mirror planes through the plate's centre)
    [fluid]       rho0, c0 (m/s, or "brennen"), aeration, mixture ("fixed_c0" or "bubbly"), gamma,
                  viscosity, gravity, initial_speed, ...
    [plate]       optional: width, depth (3D), thickness, centre, gap, velocity, velocity_table
    [time]        end, cfl, shepard_every, scheme, verlet_euler_every
    [boundary]    ghost_pressure ("copy" as the seed, or "hydrostatic"), plate_ghost_velocity
                  ("mirror" as the seed, or "plate"), plate_ghost_pressure ("copy" as the seed,
                  or "riemann")
    [limits]      blow-up detection: max_density_deviation, min_dt
    [output]      frame_every
    [numerics]    preset ("seed", the paper's scheme, or "accurate"): sets the scheme's keys above
    [air]         optional: model ("none" or "particles"), layer, side ("above" or "below"), width,
                  the air's rho0, pressure, gamma, viscosity, max_compression
    [[probes]]    name, position, on_plate

Axes: x (and y in 3D) horizontal, the last axis vertical, the tank floor at 0 and its walls
at 0 and length (and width).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import reprlib
from pathlib import Path
from typing import Any

import numpy as np

from taichi_sph.config import catalogue, checks
from taichi_sph.config.keys import _MISSING, OPTIONAL_SECTIONS, PRESETS, SECTIONS, Probe
from taichi_sph.config.scene_model import Scene, VelocityTable
from taichi_sph.config.scene_model import brennen_sound_speed as brennen_sound_speed
from taichi_sph.errors import SceneError
from taichi_sph.platform.tomlcompat import tomllib

# -- loading and validation ------------------------------------------------------------


class _Abridged(reprlib.Repr):
    """repr for error messages: one line, long and deep values cut short, and never raising
    (Python refuses str() of an integer past 4300 digits; a list nested deeper than the
    recursion limit cannot be printed whole)."""

    def __init__(self):
        super().__init__()
        self.maxlevel, self.maxlist, self.maxtuple, self.maxdict = 4, 8, 8, 4
        self.maxstring, self.maxother = 80, 80

    def repr_int(self, x, level):
        if x.bit_length() > 200:
            return f"<an integer of about {int(x.bit_length() * math.log10(2)) + 1} digits>"
        return repr(x)


_show = _Abridged().repr


def _name(text: str) -> str:
    """A key or section name as written by the user, quoted when it would not print on one line."""
    return text if text.isprintable() and text.strip() == text and text else repr(text)


def _expect(meta: dict, annotation: str) -> str:
    parts = []
    if "tuple[str" in annotation:
        parts.append("a list of strings")
    elif "tuple" in annotation:
        parts.append("a list of numbers")
    elif "bool" in annotation:
        parts.append("true or false")
    elif "int" in annotation and "float" not in annotation:
        parts.append("an integer")
    elif "float" in annotation:
        parts.append("a number")
    elif "str" in annotation:
        parts.append("a string")
    if "str" in annotation and "float" in annotation:
        parts = ['a number or "brennen"']
    bounds = [f"{op} {meta[k]:g}" for k, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))
              if meta[k] is not None]
    if bounds:
        parts.append(" and ".join(bounds))
    if meta["choices"]:
        parts = ["one of " + ", ".join(repr(c) for c in meta["choices"])]
    return " ".join(parts) + f" ({meta['doc']})"


def _in_range(value: float, meta) -> bool:
    """Is `value` inside the key's bounds (gt, ge, lt, le; each None for no bound)?"""
    tests = (("gt", lambda a, b: a > b), ("ge", lambda a, b: a >= b), ("lt", lambda a, b: a < b),
             ("le", lambda a, b: a <= b))
    return all(meta[k] is None or ok(value, meta[k]) for k, ok in tests)


def _coerce(where: str, value: Any, f: dataclasses.Field) -> Any:
    annotation = str(f.type)
    meta = f.metadata
    bad = SceneError(f"{where} = {_show(value)}: expected {_expect(meta, annotation)}")
    if value is None:
        return None
    if "tuple[str" in annotation:  # names (resolution.symmetry's axes): what they may be is a check's
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise bad
        return tuple(value)
    if "tuple" in annotation:
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise bad
        try:
            value = tuple(float(v) for v in value)
        except OverflowError:  # an integer past the float range
            raise bad from None
        if not all(math.isfinite(v) for v in value) or not all(_in_range(v, meta) for v in value):
            raise bad
        if "int" in annotation:
            if not all(v.is_integer() and v >= 1 for v in value):
                raise SceneError(f"{where} = {list(value)!r}: expected positive integers ({meta['doc']})")
            value = tuple(int(v) for v in value)
        return value
    if "str" in annotation and isinstance(value, str):
        if "float" in annotation and value != "brennen":
            raise bad
        if meta["choices"] and value not in meta["choices"]:
            raise bad
        return value
    if "bool" in annotation:
        if not isinstance(value, bool):
            raise bad
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise bad
    if "float" in annotation:
        try:
            value = float(value)
        except OverflowError:  # an integer past the float range
            raise bad from None
        if not math.isfinite(value):
            raise bad
    elif "int" in annotation:
        if isinstance(value, float) and not value.is_integer():
            raise bad
        value = int(value)
    else:
        raise bad
    if not _in_range(value, meta):
        raise bad
    if meta["choices"] and value not in meta["choices"]:
        raise bad
    return value


def _build(cls: type, where: str, table: Any) -> Any:
    if not isinstance(table, dict):
        raise SceneError(f"[{where}] must be a table of keys, got {_show(table)}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for name in table:
        if name not in fields:
            raise SceneError(f"{where}.{_name(name)}: unknown key; expected one of {', '.join(fields)}")
    values = {}
    for name, f in fields.items():
        if name in table:
            values[name] = _coerce(f"{where}.{name}", table[name], f)
        elif f.default is _MISSING:
            raise SceneError(f"{where}.{name}: missing; expected {_expect(f.metadata, str(f.type))}")
    return cls(**values)


def parse_override(text: str) -> tuple[str, str, Any]:
    """'section.key=value' -> (section, key, value); the value is read as TOML, else as a string
    (also when the text holds more than the one TOML value, e.g. "5\\nw = 3")."""
    if "=" not in text:
        raise SceneError(f"--set {text!r}: expected section.key=value")
    path, raw = text.split("=", 1)
    parts = path.strip().split(".")
    if len(parts) != 2 or not all(parts):
        raise SceneError(f"--set {text!r}: expected section.key=value with one dot, e.g. plate.velocity=5")
    try:
        parsed = tomllib.loads(f"v = {raw.strip()}")
    except (ValueError, RecursionError):  # not TOML; an integer past 4300 digits; nesting past the stack
        parsed = {}
    value = parsed["v"] if list(parsed) == ["v"] else raw.strip()
    return parts[0], parts[1], value


def from_dict(raw: dict, overrides: list[str] = (), *, text: str = "", source: str = "<scene>",
              base_dir: Path | None = None) -> Scene:
    raw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in raw.items()}
    given_by_set = set()  # (section, key) given with --set
    for item in overrides:
        section, name, value = parse_override(item)
        if section not in SECTIONS:
            raise SceneError(f"--set {item!r}: unknown section {section!r}; expected one of {', '.join(SECTIONS)}")
        fields = {f.name for f in dataclasses.fields(SECTIONS[section])}
        if name not in fields:
            raise SceneError(f"--set {item!r}: unknown key {section}.{_name(name)}; "
                             f"expected one of {', '.join(fields)}")
        table = raw.setdefault(section, {})
        if not isinstance(table, dict):
            raise SceneError(f"--set {item!r}: [{section}] must be a table of keys, got {_show(table)}")
        table[name] = value
        given_by_set.add((section, name))
    _apply_preset(raw, given_by_set)

    for name in raw:
        if name not in SECTIONS and name != "probes":
            raise SceneError(f"[{_name(name)}]: unknown section; "
                             f"expected one of {', '.join(list(SECTIONS) + ['probes'])}")
    parts = {}
    for name, cls in SECTIONS.items():
        if name in raw:
            parts[name] = _build(cls, name, raw[name])
        elif name in OPTIONAL_SECTIONS:
            parts[name] = None if name in ("plate", "air") else cls()
        else:
            raise SceneError(f"[{name}]: missing section")
    probes_raw = raw.get("probes", [])
    if not isinstance(probes_raw, list):
        raise SceneError("probes: expected an array of tables [[probes]]")
    probes = tuple(_build(Probe, f"probes[{i}]", p) for i, p in enumerate(probes_raw))

    table = None
    plate = parts["plate"]
    if plate is not None and plate.velocity_table:
        table = load_velocity_table(Path(base_dir or ".") / plate.velocity_table, "plate.velocity_table")

    scene = Scene(info=parts["scene"], tank=parts["tank"], resolution=parts["resolution"], fluid=parts["fluid"],
                  plate=plate, time=parts["time"], boundary=parts["boundary"], limits=parts["limits"],
                  output=parts["output"], probes=probes, numerics=parts["numerics"], text=text, source=source,
                  velocity_table=table, air=parts["air"] if parts["air"] and parts["air"].model != "none" else None)
    checks.check_geometry(scene)
    return scene


def _apply_preset(raw: dict, given_by_set: set[tuple[str, str]]) -> None:
    """Fill in the keys of the scene's numerics preset (PRESETS), in place. Keys given with
    --set always win; keys in the scene file win over a preset the file names, but a preset
    given with --set replaces the file's numerics (so `--set numerics.preset=accurate` gives the
    whole accurate scheme on any scene)."""
    numerics = raw.get("numerics", {})
    if not isinstance(numerics, dict):
        return  # _build reports the malformed section
    preset = numerics.get("preset", "seed")
    if not isinstance(preset, str) or preset not in PRESETS:
        raise SceneError(f"numerics.preset = {_show(preset)}: expected one of {', '.join(PRESETS)}")
    preset_from_set = ("numerics", "preset") in given_by_set
    for (section, name), value in PRESETS[preset].items():
        table = raw.setdefault(section, {})
        if not isinstance(table, dict) or (section, name) in given_by_set:
            continue
        if preset_from_set or name not in table:
            table[name] = value


def load(path: str | Path, overrides: list[str] = ()) -> Scene:
    """Read and validate a scene file, applying `--set` overrides. `path` may also name a
    shipped scene (`plate2d`), which any directory finds (config.catalogue)."""
    path = Path(path)
    if not path.exists() and path.suffix != catalogue.SUFFIX and path.parent == Path("."):
        path = catalogue.resolve(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise SceneError(f"scene {path}: cannot be read ({exc.strerror or exc})") from None
    except ValueError as exc:  # not UTF-8 (TOML is), or a NUL in the path
        raise SceneError(f"scene {path}: cannot be read as UTF-8 text ({exc})") from None
    try:
        raw = tomllib.loads(text)
    except (ValueError, RecursionError) as exc:  # TOMLDecodeError; an integer past 4300 digits; deep nesting
        reason = str(exc) if isinstance(exc, tomllib.TOMLDecodeError) else f"{type(exc).__name__}: {exc}"
        raise SceneError(f"scene {path}: not valid TOML ({reason})") from None
    try:
        return from_dict(raw, overrides, text=text, source=str(path), base_dir=path.parent)
    except SceneError as exc:
        raise SceneError(f"scene {path}: {exc}") from None


def load_velocity_table(path: Path, where: str) -> VelocityTable:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except OSError as exc:
        raise SceneError(f"{where} = {str(path)!r}: cannot be read ({exc.strerror or exc})") from None
    except (ValueError, csv.Error) as exc:  # not UTF-8 text, a NUL in the path, a malformed CSV line
        raise SceneError(f"{where} = {str(path)!r}: cannot be read as CSV text ({exc})") from None
    if rows and not _is_number(rows[0][0]):
        rows = rows[1:]  # header
    try:
        if any(len(r) < 2 for r in rows):
            raise ValueError
        data = np.array([[float(v) for v in r[:2]] for r in rows], dtype=float)
    except ValueError:
        raise SceneError(f"{where} = {str(path)!r}: expected rows of two numbers, time_s,velocity_ms") from None
    if len(data) < 1:
        raise SceneError(f"{where} = {str(path)!r}: the table is empty; expected rows of time_s,velocity_ms")
    if not np.all(np.isfinite(data)):
        raise SceneError(f"{where} = {str(path)!r}: holds a value that is not finite")
    if np.any(np.diff(data[:, 0]) <= 0):
        i = int(np.argmax(np.diff(data[:, 0]) <= 0)) + 1
        raise SceneError(f"{where} = {str(path)!r}: time is not increasing at row {i + 1} "
                         f"({data[i - 1, 0]:g} then {data[i, 0]:g})")
    return VelocityTable(time=data[:, 0].copy(), velocity=data[:, 1].copy())


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False
