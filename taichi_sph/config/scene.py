"""Scene files: TOML -> validated, typed `Scene`, and the quantities derived from it.

A scene is a TOML file with the sections below. Every key is declared once, in the key table
(config/keys.py), with its type, its default, its physical range and what it means; loading
refuses an unknown key, a wrong type or a non-physical value with a `SceneError` that names the
key, the value and what was expected. `--set section.key=value` overrides go through the same checks.

    [scene]       name, dim (2 or 3), description
    [tank]        length (x), width (y, 3D only), water_depth, height (top of the domain),
                  water_length, water_width (the still water's extent; default the whole floor)
    [resolution]  dx, h_over_dx, skin_over_dx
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
import functools
import math
import reprlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from taichi_sph.config import catalogue, checks
from taichi_sph.config.keys import (  # the key table; names re-exported as config.scene.X
    _MISSING,
    OPTIONAL_SECTIONS,
    PRESETS,
    SECTIONS,
    Air,
    Boundary,
    Fluid,
    Limits,
    Numerics,
    Output,
    Plate,
    Probe,
    Resolution,
    SceneInfo,
    Tank,
    Time,
)
from taichi_sph.config.tomlcompat import tomllib
from taichi_sph.errors import SceneError


def brennen_sound_speed(alpha: float, p: float, k: float = 1.0, rho_liquid: float = 1000.0,
                        rho_gas: float = 1.2) -> float:
    """Sound speed of a bubbly mixture (Brennen 1995): 1/c^2 = alpha/(k p) (rho_l (1-alpha) + rho_g alpha)."""
    if alpha <= 0:
        return math.inf
    return math.sqrt(k * p / (alpha * (rho_liquid * (1 - alpha) + rho_gas * alpha)))


@dataclass(frozen=True)
class VelocityTable:
    """A downward plate velocity against time, interpolated linearly; constant beyond its ends."""
    time: np.ndarray
    velocity: np.ndarray

    def at(self, t: float) -> float:
        return float(np.interp(t, self.time, self.velocity))

    def displacement(self, t: float) -> float:
        """Downward travel since t = 0: the exact integral of the piecewise-linear velocity."""
        ts = np.concatenate(([0.0], self.time[(self.time > 0) & (self.time < t)], [t]))
        vs = np.interp(ts, self.time, self.velocity)
        return float(np.sum(0.5 * (vs[1:] + vs[:-1]) * np.diff(ts)))


@dataclass(frozen=True)
class Scene:
    """A validated scene and its derived quantities. Build it with `load` or `from_dict`."""
    info: SceneInfo
    tank: Tank
    resolution: Resolution
    fluid: Fluid
    plate: Plate | None
    time: Time
    boundary: Boundary
    limits: Limits
    output: Output
    probes: tuple[Probe, ...]
    numerics: Numerics = Numerics()
    air: Air | None = None
    text: str = ""
    source: str = "<scene>"
    velocity_table: VelocityTable | None = None

    # -- derived quantities ------------------------------------------------------------
    @property
    def dim(self) -> int:
        return self.info.dim

    @property
    def h(self) -> float:
        """Smoothing length; the Wendland kernel's support radius is 2h."""
        return self.resolution.h_over_dx * self.resolution.dx

    @property
    def skin(self) -> float:
        """Neighbour-list skin (m): lists reach 2h + skin."""
        return self.resolution.skin_over_dx * self.resolution.dx

    @property
    def c0(self) -> float:
        if isinstance(self.fluid.c0, str):
            c = brennen_sound_speed(self.fluid.aeration, self.fluid.mixture_pressure, self.fluid.polytropic_k,
                                    self.fluid.rho0, self.fluid.gas_density)
            return self.fluid.water_sound_speed if math.isinf(c) else c
        return float(self.fluid.c0)

    @property
    def tank_extent(self) -> tuple[float, ...]:
        """Horizontal tank sizes (x) or (x, y)."""
        return (self.tank.length,) if self.dim == 2 else (self.tank.length, self.tank.width)

    @property
    def water_extent(self) -> tuple[float, ...]:
        """Horizontal sizes of the still water (x) or (x, y), from the walls at 0: the tank's
        unless tank.water_length (and water_width) leave dry floor."""
        length = self.tank.water_length if self.tank.water_length is not None else self.tank.length
        if self.dim == 2:
            return (length,)
        return (length, self.tank.water_width if self.tank.water_width is not None else self.tank.width)

    @property
    def has_dry_floor(self) -> bool:
        """Whether the still water leaves part of the floor dry (a dam break)."""
        return any(w < e for w, e in zip(self.water_extent, self.tank_extent))

    @property
    def lattice_counts(self) -> tuple[int, ...]:
        """Fluid particles along each axis of the initial block."""
        sizes = self.water_extent + (self.tank.water_depth,)
        return tuple(max(1, round(s / self.resolution.dx)) for s in sizes)

    @property
    def lattice_spacing(self) -> tuple[float, ...]:
        """Per-axis spacing: each length divided by its rounded particle count (= dx when it divides)."""
        sizes = self.water_extent + (self.tank.water_depth,)
        return tuple(s / n for s, n in zip(sizes, self.lattice_counts))

    @functools.cached_property
    def n_water(self) -> int:
        return len(self.fluid_lattice())

    @functools.cached_property
    def n_fluid(self) -> int:
        """Every particle of the fluid phases: the water's, then the air's (slots n_water on)."""
        return self.n_water + (len(self.air_lattice()) if self.air is not None else 0)

    @property
    def water_base(self) -> float:
        """Height of the water's bottom: the floor, or the top of an air layer beneath it."""
        return self.air.layer if self.air is not None and self.air.side == "below" else 0.0

    @property
    def water_surface(self) -> float:
        """Height of the still surface (tank.water_depth above the water's base)."""
        return self.water_base + self.tank.water_depth if self.water_base else self.tank.water_depth

    def air_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners of the initial air region (scene with [air])."""
        assert self.air is not None
        a = self.air
        centre = np.array(self.plate_centre if self.plate is not None else tuple(e / 2 for e in self.tank_extent))
        half = np.array(self.tank_extent) / 2 if a.width is None else np.full(self.dim - 1, a.width / 2)
        lo = np.append(np.maximum(centre - half, 0.0), 0.0 if a.side == "below" else self.water_surface)
        hi = np.append(np.minimum(centre + half, self.tank_extent), a.layer if a.side == "below"
                       else self.water_surface + a.layer)
        return lo, hi

    def air_lattice(self) -> np.ndarray:
        """Initial air positions, (n_air, dim): the air box on a lattice of spacing dx (x fastest),
        less the sites within dx/2 of the plate."""
        lo, hi = self.air_box()
        counts = [max(1, round((b - a) / self.resolution.dx)) for a, b in zip(lo, hi)]
        axes = [a + (np.arange(n) + 0.5) * (b - a) / n for a, b, n in zip(lo, hi, counts)]
        grids = np.meshgrid(*axes, indexing="ij")
        pos = np.stack([g.ravel(order="F") for g in grids], axis=1)
        if self.plate is not None:
            centre = np.array(self.plate_centre + (self.plate_bottom0 + self.plate.thickness / 2,))
            reach = np.array(self.plate_half_size) + self.resolution.dx / 2
            pos = pos[~np.all(np.abs(pos - centre) < reach, axis=1)]
        return pos

    @property
    def air_particle_mass(self) -> float:
        """Each air particle's mass: rho0_air times its lattice cell."""
        lo, hi = self.air_box()
        counts = [max(1, round((b - a) / self.resolution.dx)) for a, b in zip(lo, hi)]
        return self.air.rho0 * float(np.prod([(b - a) / n for a, b, n in zip(lo, hi, counts)]))

    @property
    def particle_mass(self) -> float:
        """rho0 times the lattice cell; a bubbly mixture's rho_m0 = (1 - alpha) rho0 + alpha rho_gas."""
        f = self.fluid
        rho = f.rho0
        if f.mixture == "bubbly" and f.aeration > 0:
            rho = (1.0 - f.aeration) * f.rho0 + f.aeration * f.gas_density
        return rho * float(np.prod(self.lattice_spacing))

    @property
    def acoustic_dt(self) -> float:
        """The time-step bound C h / c0 at rest (the CFL part of the limit)."""
        return self.time.cfl * self.h / self.c0

    @property
    def plate_centre(self) -> tuple[float, ...]:
        assert self.plate is not None
        return self.plate.centre if self.plate.centre is not None else tuple(e / 2 for e in self.tank_extent)

    @property
    def plate_half_size(self) -> tuple[float, ...]:
        """Half extents of the plate box along every axis, vertical last."""
        assert self.plate is not None
        horizontal = (self.plate.width,) if self.dim == 2 else (self.plate.width, self.plate.depth)
        return tuple(s / 2 for s in horizontal) + (self.plate.thickness / 2,)

    @property
    def plate_bottom0(self) -> float:
        assert self.plate is not None
        return self.water_surface + self.plate.gap

    @property
    def largest_plate_speed(self) -> float:
        """The largest downward plate speed the scene prescribes (m/s); 0 without a plate."""
        if self.plate is None:
            return 0.0
        if self.velocity_table is not None:
            return float(max(abs(v) for v in self.velocity_table.velocity))
        return float(self.plate.velocity)

    def plate_velocity(self, t: float) -> float:
        """Downward plate speed at time t."""
        if self.plate is None:
            return 0.0
        return self.velocity_table.at(t) if self.velocity_table is not None else self.plate.velocity

    def plate_bottom(self, t: float) -> float:
        """Height of the plate's bottom face at time t (exact for constant and tabulated speeds)."""
        travel = (self.velocity_table.displacement(t) if self.velocity_table is not None
                  else self.plate.velocity * t)
        return self.plate_bottom0 - travel

    def plate_map_offsets(self) -> list[np.ndarray]:
        """Per horizontal axis, the map probes' offsets from the plate centre: the centres of
        n equal strips across the bottom face (25 over 0.25 m puts probes at 0 and +-0.1 m)."""
        return [(np.arange(n) + 0.5) * (2 * half / n) - half
                for n, half in zip(self.output.plate_map, self.plate_half_size)]

    def derived(self) -> dict[str, float]:
        """Derived quantities, as recorded in the output file's attributes."""
        return dict(h=self.h, particle_mass=self.particle_mass, c0=self.c0, acoustic_dt=self.acoustic_dt,
                    n_fluid=self.n_fluid, support_radius=2 * self.h)

    def flat(self) -> dict[str, Any]:
        """All values as {"section.key": value} (probes as probes.<name>.<key>)."""
        out: dict[str, Any] = {}
        for section in SECTIONS:
            obj = getattr(self, "info" if section == "scene" else section)
            if obj is None:
                continue
            for f in dataclasses.fields(obj):
                value = getattr(obj, f.name)
                if value is not None:
                    out[f"{section}.{f.name}"] = value
        for p in self.probes:
            out[f"probes.{p.name}.position"] = p.position
            out[f"probes.{p.name}.on_plate"] = p.on_plate
        return out

    def fluid_lattice(self) -> np.ndarray:
        """Initial fluid positions, (n_fluid, dim): a block of cells centred on the lattice, x fastest,
        filling the still water's extent (water_extent: the whole floor unless tank.water_length
        or water_width leave some dry) from the walls at 0 up to tank.water_depth (above the
        water's base: the floor, or an air layer beneath it).

        A submerged plate (negative gap) displaces the lattice sites within dx/2 of its box, so
        that no particle starts inside it or closer to a face than the lattice spacing allows."""
        axes = [(np.arange(n) + 0.5) * s for n, s in zip(self.lattice_counts, self.lattice_spacing)]
        grids = np.meshgrid(*axes, indexing="ij")
        pos = np.stack([g.ravel(order="F") for g in grids], axis=1)
        if self.water_base:  # the column stands on an air layer (the gas piston)
            pos[:, -1] += self.water_base
        if self.plate is not None and self.plate.gap < 0:
            centre = np.array(self.plate_centre + (self.plate_bottom0 + self.plate.thickness / 2,))
            reach = np.array(self.plate_half_size) + self.resolution.dx / 2
            pos = pos[~np.all(np.abs(pos - centre) < reach, axis=1)]
        return pos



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
    if "tuple" in annotation:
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


def _coerce(where: str, value: Any, f: dataclasses.Field) -> Any:
    annotation = str(f.type)
    meta = f.metadata
    bad = SceneError(f"{where} = {_show(value)}: expected {_expect(meta, annotation)}")
    if value is None:
        return None
    if "tuple" in annotation:
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise bad
        try:
            value = tuple(float(v) for v in value)
        except OverflowError:  # an integer past the float range
            raise bad from None
        if not all(math.isfinite(v) for v in value):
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
    for k, ok in (("gt", lambda a, b: a > b), ("ge", lambda a, b: a >= b),
                  ("lt", lambda a, b: a < b), ("le", lambda a, b: a <= b)):
        if meta[k] is not None and not ok(value, meta[k]):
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
