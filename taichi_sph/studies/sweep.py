"""Run many cases of a scene on Dask: the seed's 2D flat-plate matrix, or any grid of scene keys.

The seed paper's matrix (the default) is V = 4, 5, 7 m/s on water with 0, 0.78, 1.02 and
1.6 % air, each aeration level with the numerical sound speed the seed chose for it (350, 122,
107, 86 m/s). Those sound speeds are read from the seed's table (the sound_speed_ms column of
plate_peak_pressures.csv), so they are written down once. Each case writes
<out_dir>/<scene>_V<V>_a<percent>.h5 (plate2d_V4_a0.78.h5).

A grid (`--grid KEY=V1,V2,...`, repeatable) is the cartesian product of its keys' values on
the scene; each case writes <out_dir>/<scene>_<KEY>=<VALUE>_....h5, e.g.
plate2d_plate.velocity=4_fluid.c0=350.h5. `--set` overrides apply to every case, of the matrix
or of a grid.

Each case is one `taichi-sph run` in a process of its own, on a Dask worker or in the local
pool (cases.run_files, cluster.py): a case that blows up or is refused cannot take the others
down. The files: <out_dir>/<name>.h5 once complete, its log beside it (<name>.log), and
<out_dir>/sweep.json, every case's status (for a failure: the exit status, the reason and, for a
blow-up, the step). A case whose file is already a complete run of its scene is skipped and one
that was interrupted is resumed, so an interrupted sweep is finished by running it again. The
client reads and moves the files in out_dir, so on a cluster out_dir must be on a file system
the client and the workers share.

    results = run_matrix("runs/matrix", jobs=2, extra_overrides=["resolution.dx=0.02"])
    results = run_grid("runs/grid", ["plate.velocity=4,5", "fluid.c0=350,1480"])
"""

from __future__ import annotations

import itertools
import re
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from taichi_sph.analysis.reference_tables import load_reference, same_aeration
from taichi_sph.config import catalogue
from taichi_sph.config.scene import SceneError, parse_override
from taichi_sph.errors import EXIT_INTERRUPTED, ReferenceDataError, UsageError
from taichi_sph.studies import cases
from taichi_sph.units import PERCENT

__all__ = [
    "SEED_VELOCITIES",
    "SEED_AERATIONS",
    "DEFAULT_SCENE",
    "Case",
    "GridCase",
    "matrix_cases",
    "grid_cases",
    "run_matrix",
    "run_grid",
    "add_parser",
    "cmd_sweep",
]

SEED_VELOCITIES = (4.0, 5.0, 7.0)  # m/s, the seed's plate speeds
SEED_AERATIONS = (0.0, 0.0078, 0.0102, 0.016)  # air volume fractions: 0, 0.78, 1.02, 1.6 %
DEFAULT_SCENE = catalogue.scene_dir() / "plate2d.toml"
# The keys the matrix sets itself: an extra override of one of them would make the file name lie.
MATRIX_KEYS = ("plate.velocity", "fluid.aeration", "fluid.c0")
RECORD = "sweep.json"  # every case's status, in out_dir


@dataclass(frozen=True)
class Case(cases.Case):
    """One run of the matrix: plate speed (m/s), air volume fraction, sound speed (m/s) on `scene`."""

    velocity: float
    aeration: float
    c0: float
    scene: str | Path = DEFAULT_SCENE

    @property
    def name(self) -> str:
        """The case's name and file stem: the scene's, then V and the aeration in percent, e.g.
        plate2d_V4_a0.78, plate3d_V4_a0."""
        return f"{Path(str(self.scene)).stem}_V{_number(self.velocity)}_a{_number(round(self.aeration * PERCENT, 10))}"

    def overrides(self) -> list[str]:
        return [f"plate.velocity={_number(self.velocity)}", f"fluid.aeration={_number(self.aeration)}",
                f"fluid.c0={_number(self.c0)}"]


@dataclass(frozen=True)
class GridCase(cases.Case):
    """One point of a grid: `values` ((KEY, VALUE) pairs, in --grid order) on `scene`."""

    values: tuple[tuple[str, str], ...]
    scene: str | Path = DEFAULT_SCENE

    @property
    def name(self) -> str:
        """<scene stem>_<KEY>=<VALUE>_..., e.g. plate2d_plate.velocity=4_fluid.c0=350."""
        return "_".join([Path(str(self.scene)).stem, *(f"{key}={_value_text(value)}" for key, value in self.values)])

    def overrides(self) -> list[str]:
        return [f"{key}={value}" for key, value in self.values]


def _number(value: float) -> str:
    """A number as the scene and file names want it: 4 not 4.0, 0.0078 not 7.8e-03."""
    value = float(value)
    return str(int(value)) if value.is_integer() else repr(value)


def _value_text(text: str) -> str:
    """A --grid value as a file name shows it: numbers as _number writes them, lists with their
    items joined by '-', and nothing but letters, digits and . _ + - (a value with a '/' or a
    space must not make a path or a word of its own)."""
    value = parse_override(f"x.y={text}")[2]
    if isinstance(value, bool):
        shown = str(value).lower()
    elif isinstance(value, (int, float)):
        shown = _number(value)
    elif isinstance(value, list):
        shown = "-".join(_value_text(str(item)) if not isinstance(item, str) else item for item in value)
    else:
        shown = str(value)
    return re.sub(r"[^A-Za-z0-9._+-]+", "-", shown).strip("-") or "empty"


# --------------------------------------------------------------------------- the matrix and grids


def seed_sound_speeds(reference_dir: str | Path | None = None) -> dict[float, float]:
    """Aeration fraction -> the seed's c0 (m/s), from the reference table."""
    return load_reference(reference_dir).seed_sound_speeds()


def _sound_speed(aeration: float, speeds: Mapping[float, float]) -> float:
    for level, c0 in speeds.items():
        if same_aeration(level, aeration):
            return float(c0)
    known = ", ".join(f"{a:g}" for a in speeds)
    raise ValueError(f"aeration {aeration:g}: no sound speed for it (the seed's levels are {known})")


def matrix_cases(velocities: Iterable[float] = SEED_VELOCITIES, aerations: Iterable[float] = SEED_AERATIONS,
                 sound_speeds: Mapping[float, float] | None = None, scene: str | Path = DEFAULT_SCENE) -> list[Case]:
    """Every velocity x aeration on `scene`, each aeration with its sound speed (default: the seed's)."""
    speeds = sound_speeds if sound_speeds is not None else seed_sound_speeds()
    aerations = list(aerations)
    c0s = [_sound_speed(a, speeds) for a in aerations]
    return [Case(float(v), float(a), c, scene) for v, (a, c) in itertools.product(velocities, zip(aerations, c0s))]


def _split_values(text: str) -> list[str]:
    """'4,5,[1,2]' -> ['4', '5', '[1,2]']: commas inside brackets or quotes stay in their value."""
    values, depth, quote, current = [], 0, "", ""
    for char in text:
        if quote:
            quote = "" if char == quote else quote
        elif char in "\"'":
            quote = char
        elif char == "[":
            depth += 1
        elif char == "]":
            depth -= 1
        elif char == "," and depth == 0:
            values.append(current.strip())
            current = ""
            continue
        current += char
    values.append(current.strip())
    return values


def parse_grid(items: Sequence[str]) -> list[tuple[str, list[str]]]:
    """The --grid options ('KEY=V1,V2,...') as (KEY, [values]); UsageError naming the option
    for a missing '=', an empty or repeated value, or a key given twice."""
    grid, seen = [], set()
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        values = _split_values(text) if sep else []
        if not sep or not key or not values or any(not v for v in values):
            raise UsageError(f"--grid {item}: expected KEY=V1,V2,... e.g. plate.velocity=4,5,7")
        section, name, _ = parse_override(f"{key}={values[0]}")  # one dot, section.key
        key = f"{section}.{name}"
        if key in seen:
            raise UsageError(f"--grid {item}: {key} is already a --grid key; give all its values in one --grid")
        seen.add(key)
        shown = [_value_text(v) for v in values]
        repeated = sorted({s for s in shown if shown.count(s) > 1})
        if repeated:
            raise UsageError(f"--grid {item}: the value {repeated[0]} is given twice")
        grid.append((key, values))
    return grid


def grid_cases(grid: Sequence[str], scene: str | Path = DEFAULT_SCENE) -> list[GridCase]:
    """The cartesian product of the --grid options on `scene` (the last key varies fastest)."""
    axes = parse_grid(grid)
    return [GridCase(tuple(zip([key for key, _ in axes], point)), scene)
            for point in itertools.product(*(values for _, values in axes))]


def _own_keys(case: cases.Case) -> list[str]:
    return [o.split("=", 1)[0].strip() for o in case.overrides()]


def _check_extra(extra_overrides: Sequence[str], own_keys: Sequence[str] = MATRIX_KEYS,
                 use: str = "use --velocities / --aerations") -> None:
    """Refuse malformed extra overrides and ones that set the sweep's own keys."""
    for item in extra_overrides:
        section, key, _ = parse_override(item)
        if f"{section}.{key}" in own_keys:
            raise SceneError(f"--set {item}: the sweep sets {section}.{key} itself ({use})")


def run_matrix(out_dir: str | Path, velocities: Iterable[float] = SEED_VELOCITIES,
               aerations: Iterable[float] = SEED_AERATIONS, jobs: int | None = None, redo: bool = False,
               extra_overrides: Sequence[str] = (), arch: str = "cpu", fp: int | str = 32, *,
               scene: str | Path = DEFAULT_SCENE, sound_speeds: Mapping[float, float] | None = None,
               on_result: Callable[[cases.CaseResult], None] | None = None, scheduler: str = "local",
               cluster_config: str | Path | None = None) -> list[cases.CaseResult]:
    """Run every velocity x aeration case of `scene` into out_dir (cases.run_files); one CaseResult
    per case, in matrix order. sound_speeds maps aeration fraction -> c0 (default: the seed's,
    from the reference table). Raises ValueError / SceneError for a bad matrix or override."""
    extra_overrides = list(extra_overrides)
    _check_extra(extra_overrides)
    matrix = matrix_cases(velocities, aerations, sound_speeds, catalogue.resolve(scene))
    return cases.run_files(out_dir, matrix, extra_overrides=extra_overrides, redo=redo, arch=arch, fp=fp,
                           scheduler=scheduler, jobs=jobs, cluster_config=cluster_config, on_result=on_result,
                           record=RECORD)


def run_grid(out_dir: str | Path, grid: Sequence[str], jobs: int | None = None, redo: bool = False,
             extra_overrides: Sequence[str] = (), arch: str = "cpu", fp: int | str = 32, *,
             scene: str | Path = DEFAULT_SCENE, on_result: Callable[[cases.CaseResult], None] | None = None,
             scheduler: str = "local", cluster_config: str | Path | None = None) -> list[cases.CaseResult]:
    """Run the cartesian product of `grid` ('KEY=V1,V2,...' strings) on `scene` into out_dir
    (cases.run_files). Every case's scene is loaded first, so a bad key or value is refused (SceneError
    naming it) before anything runs."""
    extra_overrides = list(extra_overrides)
    points = grid_cases(grid, catalogue.resolve(scene))
    _check_extra(extra_overrides, _own_keys(points[0]), "it is a --grid key")
    for case in points:
        case.load_scene(extra_overrides)
    return cases.run_files(out_dir, points, extra_overrides=extra_overrides, redo=redo, arch=arch, fp=fp,
                           scheduler=scheduler, jobs=jobs, cluster_config=cluster_config, on_result=on_result,
                           record=RECORD)


# --------------------------------------------------------------------------- command line


def add_parser(subparsers) -> None:
    """Register `taichi-sph sweep OUT_DIR [--grid KEY=V1,V2 ...] [--jobs N] [--scheduler ...] [--redo] ...`."""
    q = subparsers.add_parser("sweep", help="run the seed's velocity x aeration matrix of plate2d, or a --grid")
    q.add_argument("out_dir", metavar="OUT_DIR", help="directory for the run files (<scene>_V<V>_a<percent>.h5)")
    q.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="run the cartesian product of these values instead of the matrix (repeatable), "
                        "e.g. --grid plate.velocity=4,5 --grid resolution.dx=0.02,0.01")
    cases.add_options(q, "the number of CPUs", redo="file is already complete", keep_awake=False)
    q.add_argument("--velocities", default=None,
                   help=f"plate speeds in m/s (default {','.join(_number(v) for v in SEED_VELOCITIES)})")
    q.add_argument("--aerations", default=None,
                   help="air volume fractions, each with the seed's c0 (default "
                        f"{','.join(_number(a) for a in SEED_AERATIONS)})")
    q.add_argument("--scene", default=str(DEFAULT_SCENE),
                   help="a shipped scene's name (plate3d) or a scene file (default plate2d)")
    q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override passed to every case, e.g. --set resolution.dx=0.02 (repeatable)")


def _result_line(result: cases.CaseResult) -> str:
    wall = "" if result.wall_time is None else f", run loop {result.wall_time:.1f} s"
    took = f" in {result.elapsed:.1f} s" if result.elapsed else ""
    note = f": {result.message}" if result.message else ""
    return f"{result.file.name}: {result.status}{took}{wall}{note}"


def cmd_sweep(args) -> int:
    """Run the matrix or the grid, print a line per case as it ends and a summary; exit 1 if any failed."""
    cases.check_options(args)
    grid = getattr(args, "grid", [])
    if grid and (args.velocities is not None or args.aerations is not None):
        raise UsageError("--grid replaces the velocity x aeration matrix: give no --velocities or --aerations with it")
    where = dict(jobs=args.jobs, redo=args.redo, extra_overrides=args.set, arch=args.arch, fp=args.fp,
                 scene=args.scene, scheduler=getattr(args, "scheduler", "local"),
                 cluster_config=getattr(args, "cluster_config", None),
                 on_result=lambda r: print(_result_line(r), flush=True))
    try:
        if grid:
            results = run_grid(args.out_dir, grid, **where)
        else:
            velocities = cases.number_list("--velocities", args.velocities or ",".join(map(str, SEED_VELOCITIES)),
                                           "4,5,7")
            aerations = cases.number_list("--aerations", args.aerations or ",".join(map(str, SEED_AERATIONS)),
                                          "4,5,7")
            results = run_matrix(args.out_dir, velocities, aerations, **where)
    except (ValueError, ReferenceDataError) as exc:
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:
        print("sweep: interrupted; run it again to finish (complete cases are skipped)", file=sys.stderr)
        return EXIT_INTERRUPTED
    failed = [r for r in results if not r.ok]
    print(f"sweep: {len(results) - len(failed)} of {len(results)} cases complete in {args.out_dir}"
          + (f"; {len(failed)} failed: {', '.join(r.file.name for r in failed)} (see their .log files and "
             f"{RECORD})" if failed else ""))
    return 1 if failed else 0
