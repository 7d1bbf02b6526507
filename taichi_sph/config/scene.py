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

from taichi_sph.config import catalogue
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

# Particle slots are indexed by Taichi i32 fields (sph/particles.py), so no scene may hold more.
MAX_PARTICLES = 2 ** 31 - 1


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
    _check_geometry(scene)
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


# The keys of the sizes along x and y, for messages about a relation between them.
PLATE_SIZE_KEYS = ("plate.width", "plate.depth")
TANK_SIZE_KEYS = ("tank.length", "tank.width")
WATER_SIZE_KEYS = ("tank.water_length", "tank.water_width")
# A water extent within this of the tank's is the tank's (TOML decimals against a sum of them).
WATER_EXTENT_SLACK = 1e-12


def _check_water_extent(s: Scene) -> None:
    """tank.water_length (and water_width): only the horizontal axes a scene has, and inside the
    tank. How thin the water may be is the resolution check's (two kernel supports across)."""
    if s.dim == 2 and s.tank.water_width is not None:
        raise SceneError(f"tank.water_width = {s.tank.water_width!r}: only 3D scenes have a width; remove it "
                         f"or set scene.dim = 3")
    for key_name, tank_key, size, extent in zip(WATER_SIZE_KEYS, TANK_SIZE_KEYS, s.water_extent, s.tank_extent):
        if size > extent + WATER_EXTENT_SLACK:
            raise SceneError(f"{key_name} = {size!r}: the water would reach past the tank's wall; expected at "
                             f"most {tank_key} = {extent!r} (the water fills from the wall at 0)")


def _check_water_under_plate(s: Scene) -> None:
    """With a plate, the water's free edge (tank.water_length, water_width) must be clear of the
    plate: at least one kernel support (2 h) beyond the plate's far edge, so that the plate
    meets still water across its whole face and its edge jets start over water, not at the
    water's edge."""
    for axis, (size, extent) in enumerate(zip(s.water_extent, s.tank_extent)):
        far_edge = s.plate_centre[axis] + s.plate_half_size[axis]
        if size >= extent - WATER_EXTENT_SLACK or size >= far_edge + 2 * s.h:
            continue
        name = "xy"[axis]
        raise SceneError(f"{WATER_SIZE_KEYS[axis]} = {size!r}: the water's edge would be under or beside the "
                         f"plate, which spans {name} up to {far_edge:g} m; expected at least {far_edge + 2 * s.h:g} "
                         f"m (the plate's edge plus a kernel support, 2 h = {2 * s.h:g} m), or no [plate] for "
                         f"a dam break on a dry floor")


BUBBLY_MAX_AERATION = 0.2  # void fractions beyond are no dilute bubbly mixture


def _check_bubbly(s: Scene) -> None:
    """fluid.mixture = 'bubbly': a dilute void fraction, the liquid's sound speed a number, one atmosphere."""
    f = s.fluid
    if not 0 <= f.aeration < BUBBLY_MAX_AERATION:
        raise SceneError(f"fluid.aeration = {f.aeration!r}: expected 0 <= aeration < {BUBBLY_MAX_AERATION:g} for "
                         "fluid.mixture = 'bubbly' (a dilute bubbly mixture; 0.0078 is 0.78 %)")
    if isinstance(f.c0, str):
        raise SceneError(f"fluid.c0 = {f.c0!r}: fluid.mixture = 'bubbly' takes the liquid's own sound speed "
                         "(water: 1480 m/s); the mixture's follows from the bubbles")
    if s.air is not None and s.air.pressure != f.atmosphere:
        raise SceneError(f"air.pressure = {s.air.pressure!r}: the air's atmosphere must be the bubbles' one, "
                         f"fluid.atmosphere = {f.atmosphere!r}")
    if f.min_pressure is not None and f.min_pressure <= -f.atmosphere:
        raise SceneError(f"fluid.min_pressure = {f.min_pressure!r}: a bubbly mixture's gauge pressure cannot "
                         f"reach the vacuum, -fluid.atmosphere = {-f.atmosphere:g} Pa")


def _check_air(s: Scene) -> None:
    """An air region (air.model = 'particles'): thick enough for the resolution, inside the
    domain, and around the plate when there is one (the cushion forms under it)."""
    a = s.air
    if a.layer < 4 * s.h:
        raise SceneError(f"air.layer = {a.layer!r}: the air region must span at least two kernel supports (4 h = "
                         f"{4 * s.h:g} m at resolution.dx = {s.resolution.dx!r}); expected air.layer >= {4 * s.h:g}")
    if a.width is not None and a.width < 4 * s.h:
        raise SceneError(f"air.width = {a.width!r}: expected at least two kernel supports, 4 h = {4 * s.h:g} m")
    lo, hi = s.air_box()
    if a.side == "above" and hi[-1] > s.tank.height:
        raise SceneError(f"air.layer = {a.layer!r}: the air would reach {hi[-1]:g} m (the still surface at "
                         f"{s.water_surface:g} m plus the layer), above tank.height = {s.tank.height!r}")
    if s.fluid.min_pressure is not None and s.fluid.min_pressure < -a.pressure:
        raise SceneError(f"fluid.min_pressure = {s.fluid.min_pressure!r}: with air the water's gauge pressure "
                         f"cannot fall below the vacuum, -air.pressure = {-a.pressure:g} Pa")
    if s.plate is None:
        return
    if a.side == "below":
        raise SceneError("air.side = 'below' does not combine with [plate]: an air layer under the water is the "
                         "gas piston's; a plate meets the air above the surface (air.side = 'above')")
    plate_lo = np.append(np.array(s.plate_centre) - np.array(s.plate_half_size[:-1]), s.plate_bottom0)
    plate_hi = np.append(np.array(s.plate_centre) + np.array(s.plate_half_size[:-1]),
                         s.plate_bottom0 + s.plate.thickness)
    margin = 2 * s.h
    for axis in range(s.dim - 1):
        if plate_lo[axis] - margin < lo[axis] - 1e-12 and lo[axis] > 0 or \
                plate_hi[axis] + margin > hi[axis] + 1e-12 and hi[axis] < s.tank_extent[axis]:
            raise SceneError(f"air.width = {a.width!r}: the air region spans {'xy'[axis]} = [{lo[axis]:g}, "
                             f"{hi[axis]:g}] m and misses part of the plate ({plate_lo[axis]:g} to {plate_hi[axis]:g} "
                             f"m) and its kernel support (2 h = {margin:g} m); expected air.width >= "
                             f"{plate_hi[axis] - plate_lo[axis] + 2 * margin:g}")
    if s.plate.gap < 0 or plate_hi[-1] + margin > hi[-1]:
        raise SceneError(f"air.layer = {a.layer!r}: the air region ({lo[-1]:g} to {hi[-1]:g} m) misses the plate, "
                         f"which starts at {plate_lo[-1]:g} to {plate_hi[-1]:g} m (plate.gap = {s.plate.gap!r}); "
                         f"expected plate.gap >= 0 and air.layer >= plate.gap + plate.thickness + 2 h = "
                         f"{s.plate.gap + s.plate.thickness + margin:g}")


def _check_geometry(s: Scene) -> None:
    """Relations between keys that no single key's range can express."""
    _check_dimensions(s)
    _check_water_extent(s)
    _check_resolution(s)
    _check_sound_speed(s)
    if s.plate is not None:
        _check_plate(s)
    if s.air is not None:
        _check_air(s)
    if s.fluid.mixture == "bubbly":
        _check_bubbly(s)
    _check_scheme(s)
    _check_probes(s)
    _check_plate_map(s)


def _check_dimensions(s: Scene) -> None:
    """tank.width only in 3D, and the still surface below the tank's top."""
    d = s.dim
    if d == 3 and s.tank.width is None:
        raise SceneError("tank.width: missing; a 3D scene (scene.dim = 3) needs the tank width along y (m)")
    if d == 2 and s.tank.width is not None:
        raise SceneError(f"tank.width = {s.tank.width!r}: only 3D scenes have a width; remove it or set scene.dim = 3")
    if s.water_surface >= s.tank.height:
        raise SceneError(f"tank.water_depth = {s.tank.water_depth!r}: expected below tank.height = {s.tank.height!r}"
                         + (f" less the air layer beneath it (air.layer = {s.air.layer!r})" if s.water_base else ""))


def _water_sizes(s: Scene) -> dict[str, float]:
    """The water's sizes, each under the key that set it: a dry floor is no constraint on dx."""
    given = (s.tank.water_length, s.tank.water_width)
    sizes = {(w if g is not None else t): size
             for w, t, g, size in zip(WATER_SIZE_KEYS, TANK_SIZE_KEYS, given, s.water_extent)}
    sizes["tank.water_depth"] = s.tank.water_depth
    return sizes


def _check_resolution(s: Scene) -> None:
    """resolution.dx against the water: two kernel supports across its smallest size, and at
    most MAX_PARTICLES fluid particles."""
    sizes = _water_sizes(s)
    smallest_key = min(sizes, key=sizes.get)
    smallest = sizes[smallest_key]
    if 4 * s.h > smallest and smallest_key in WATER_SIZE_KEYS:
        raise SceneError(f"{smallest_key} = {smallest!r}: the water is too thin for the resolution; it must span "
                         f"at least two kernel supports (4 h = 4 resolution.h_over_dx resolution.dx = {4 * s.h:g} "
                         f"m, {4 * s.resolution.h_over_dx:g} particles), so expected {smallest_key} >= "
                         f"{4 * s.h:g} or resolution.dx <= {smallest / (4 * s.resolution.h_over_dx):g}")
    if 4 * s.h > smallest:
        raise SceneError(f"resolution.dx = {s.resolution.dx!r}: too coarse for the tank; the smallest water "
                         f"dimension ({smallest_key} = {smallest:g} m) must span at least two kernel supports "
                         f"(4 h = 4 resolution.h_over_dx dx = {4 * s.h:g} m), "
                         f"so expected dx <= {smallest / (4 * s.resolution.h_over_dx):g}")
    # Before anything computes s.lattice_counts: round() of an infinite ratio raises.
    ratios = [size / s.resolution.dx for size in sizes.values()]
    n_lattice = math.prod(s.lattice_counts) if all(math.isfinite(r) for r in ratios) else math.inf
    if n_lattice > MAX_PARTICLES:
        raise SceneError(f"resolution.dx = {s.resolution.dx!r}: too fine for the tank "
                         f"({', '.join(f'{k} = {v:g} m' for k, v in sizes.items())}); it gives {n_lattice:.3g} "
                         f"fluid particles, expected at most {MAX_PARTICLES} (32-bit particle indices)")


def _check_sound_speed(s: Scene) -> None:
    """A positive, finite sound speed (Brennen's where fluid.c0 names it), and so a positive acoustic time step."""
    try:
        c0 = s.c0
    except ZeroDivisionError:  # Brennen's alpha (rho_l (1 - alpha) + rho_g alpha) underflows to 0
        c0 = math.nan
    if not 0 < c0 < math.inf:
        f = s.fluid
        if isinstance(f.c0, str):
            raise SceneError(f"fluid.c0 = {f.c0!r}: Brennen's sound speed is {c0:g} m/s from fluid.aeration = "
                             f"{f.aeration!r}, fluid.mixture_pressure = {f.mixture_pressure!r}, fluid.polytropic_k = "
                             f"{f.polytropic_k!r}, fluid.rho0 = {f.rho0!r} and fluid.gas_density = "
                             f"{f.gas_density!r}; expected a positive sound speed")
        raise SceneError(f"fluid.c0 = {f.c0!r}: expected a positive sound speed")
    if not 0 < s.acoustic_dt < math.inf:
        raise SceneError(f"fluid.c0 = {c0:g} m/s: the time step time.cfl h / c0 = {s.acoustic_dt:g} s (time.cfl = "
                         f"{s.time.cfl!r}, h = resolution.h_over_dx dx = {s.h:g} m) is not a positive number")


def _check_plate(s: Scene) -> None:
    """The plate: its keys for the scene's dimension, inside the tank, over water, and a kernel
    support clear of the floor and of the tank's top."""
    d, p = s.dim, s.plate
    if d == 3 and p.depth is None:
        raise SceneError("plate.depth: missing; a 3D plate (scene.dim = 3) needs its extent along y (m)")
    if d == 2 and p.depth is not None:
        raise SceneError(f"plate.depth = {p.depth!r}: only 3D plates have a depth; remove it or set scene.dim = 3")
    if p.centre is not None and len(p.centre) != d - 1:
        raise SceneError(f"plate.centre = {list(p.centre)!r}: expected {d - 1} horizontal coordinate(s) "
                         f"(scene.dim = {d})")
    half = s.plate_half_size
    for axis, (c, hs, extent) in enumerate(zip(s.plate_centre, half, s.tank_extent)):
        if c - hs < -1e-12 or c + hs > extent + 1e-12:
            name = "xy"[axis]
            raise SceneError(f"plate.centre = {list(s.plate_centre)!r}: the plate ({PLATE_SIZE_KEYS[axis]} = "
                             f"{2 * hs:g} m) spans {name} = [{c - hs:g}, {c + hs:g}] m, outside the tank "
                             f"[0, {extent:g}] m ({TANK_SIZE_KEYS[axis]})")
    _check_water_under_plate(s)
    top = s.plate_bottom0 + p.thickness
    if s.plate_bottom0 < 2 * s.h:
        raise SceneError(f"plate.gap = {p.gap!r}: the plate's bottom face would start {s.plate_bottom0:g} m "
                         f"above the floor (tank.water_depth + plate.gap); expected at least one kernel support "
                         f"(2 h = 2 resolution.h_over_dx resolution.dx = {2 * s.h:g} m), "
                         f"so gap >= {2 * s.h - s.tank.water_depth:g}")
    if top + 2 * s.h > s.tank.height:
        raise SceneError(f"plate.gap = {p.gap!r}: the plate top ({top:g} m: tank.water_depth + plate.gap + "
                         f"plate.thickness) plus the kernel support (2 h = 2 resolution.h_over_dx resolution.dx = "
                         f"{2 * s.h:g} m) must stay below tank.height = {s.tank.height!r}")


def _check_scheme(s: Scene) -> None:
    """time.scheme = 'verlet' only without velocity-dependent forces."""
    b = s.boundary
    if s.time.scheme == "verlet":
        # the leapfrog in time, u^{n+1} = u^{n-1} + 2 a^n dt, grows a parasitic mode under a force
        # that damps velocity; these terms are such forces (the coarse piston and plate run into
        # the density band or read 3x the acoustic pressure: tests/test_numerics_combinations.py)
        clashes = [k for k, on in (("boundary.plate_ghost_pressure = 'riemann'", b.plate_ghost_pressure == "riemann"),
                                   ("boundary.tank_ghost_pressure = 'riemann'", b.tank_ghost_pressure == "riemann"),
                                   (f"fluid.riemann_dissipation = {s.fluid.riemann_dissipation!r}",
                                    s.fluid.riemann_dissipation > 0)) if on]
        if clashes:
            raise SceneError(f"time.scheme = 'verlet' does not combine with {' and '.join(clashes)}: the Verlet "
                             "leapfrog is unstable under their velocity-dependent forces; use time.scheme = "
                             "'symplectic' (or 'euler')")


def _check_probes(s: Scene) -> None:
    """Each probe: a unique identifier as its name, and its position on the plate's bottom face
    (on_plate) or inside the tank."""
    names = [pr.name for pr in s.probes]
    for pr in s.probes:
        if names.count(pr.name) > 1:
            raise SceneError(f"probes: the name {pr.name!r} is used twice")
        if not pr.name.isidentifier():
            raise SceneError(f"probes: name {pr.name!r}: expected letters, digits and underscores")
        if pr.on_plate:
            _check_plate_probe(s, pr)
        else:
            _check_tank_probe(s, pr)


def _check_plate_probe(s: Scene, pr: Probe) -> None:
    """A probe on the plate: a plate, and offsets from its centre within its bottom face."""
    d = s.dim
    if s.plate is None:
        raise SceneError(f"probes.{pr.name}.on_plate = true: the scene has no [plate]")
    if len(pr.position) != d - 1:
        raise SceneError(f"probes.{pr.name}.position = {list(pr.position)!r}: expected {d - 1} offset(s) "
                         f"from the plate centre along the bottom face (scene.dim = {d})")
    for axis, (off, hs) in enumerate(zip(pr.position, s.plate_half_size)):
        if abs(off) > hs + 1e-12:
            raise SceneError(f"probes.{pr.name}.position = {list(pr.position)!r}: outside the plate's "
                             f"bottom face (half width {hs:g} m, {PLATE_SIZE_KEYS[axis]} / 2)")


def _check_tank_probe(s: Scene, pr: Probe) -> None:
    """A fixed probe: dim coordinates, inside the tank."""
    d = s.dim
    if len(pr.position) != d:
        raise SceneError(f"probes.{pr.name}.position = {list(pr.position)!r}: expected {d} coordinates "
                         f"(scene.dim = {d})")
    box = s.tank_extent + (s.tank.height,)
    keys = TANK_SIZE_KEYS[:d - 1] + ("tank.height",)
    axes = ("x", "y")[:d - 1] + ("z",)
    for x, e, k, axis in zip(pr.position, box, keys, axes):
        if not 0 <= x <= e:
            raise SceneError(f"probes.{pr.name}.position = {list(pr.position)!r}: outside the tank "
                             f"({axis} = {x:g} m, expected 0 to {k} = {e:g})")


def _check_plate_map(s: Scene) -> None:
    """output.plate_map: a plate, and a count per horizontal axis."""
    d = s.dim
    if s.output.plate_map:
        if s.plate is None:
            raise SceneError(f"output.plate_map = {list(s.output.plate_map)!r}: the scene has no [plate]")
        if len(s.output.plate_map) != d - 1:
            raise SceneError(f"output.plate_map = {list(s.output.plate_map)!r}: expected {d - 1} count(s), "
                             f"one per horizontal axis of the plate (scene.dim = {d})")
