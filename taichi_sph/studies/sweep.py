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

Each case is one `python -m taichi_sph run` subprocess on a Dask worker (cluster.py: a local
cluster by default, or a running scheduler, or SLURM / PBS jobs): a case that blows up or is
refused cannot take the others down, and each gets its own Taichi runtime. A case writes
<out_dir>/partial/<name>.h5 and it is moved to <out_dir>/<name>.h5 only when complete (a failed
case's file to <out_dir>/failed/); a log of its output sits beside it (<name>.log), and
<out_dir>/sweep.json records every case's status (for a failure: the exit status, the reason
and, for a blow-up, the step). A case whose file is already complete, with the same overrides,
is skipped and one that was interrupted is resumed, so an interrupted sweep is finished by
running it again. The client reads and moves the files in out_dir, so on a cluster out_dir must
be on a file system the client and the workers share.

    results = run_matrix("runs/matrix", jobs=2, extra_overrides=["resolution.dx=0.02"])
    results = run_grid("runs/grid", ["plate.velocity=4,5", "fluid.c0=350,1480"])
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import h5py

from taichi_sph.analysis.reference_tables import load_reference, same_aeration
from taichi_sph.config import catalogue
from taichi_sph.config.scene import SceneError, parse_override
from taichi_sph.errors import EXIT_INTERRUPTED, ReferenceDataError, UsageError
from taichi_sph.platform import backend
from taichi_sph.studies import cases, cluster
from taichi_sph.units import PERCENT

__all__ = [
    "SEED_VELOCITIES",
    "SEED_AERATIONS",
    "DEFAULT_SCENE",
    "Case",
    "GridCase",
    "CaseResult",
    "matrix_cases",
    "grid_cases",
    "case_command",
    "run_case",
    "run_cases",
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
XDMF = (".xdmf",)  # the run's ParaView index, written beside its HDF5 file (io/hdf5.py), moved with it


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


@dataclass(frozen=True)
class CaseResult:
    """What became of one case.

    status: 'complete' (ran now), 'skipped' (already complete), 'failed', or 'not run'
    (the sweep was interrupted first). file: the case's file under its final name (there only
    when complete). wall_time is the run loop's time as the file records it (s, None when the
    file has none); elapsed the subprocess's wall-clock time (s, 0 when skipped). message: for a
    failed case the exit status and the reason (a blow-up's from its file, else the last line of
    its error output); otherwise notes such as a rerun of a stale file. step: where a blow-up
    happened. kept: where the file of a case that did not complete is (failed/<name>.h5, or
    partial/<name>.h5 to resume). worker, host, kernel_cache: where it ran, and the kernel cache
    it used.
    """

    case: cases.Case
    file: Path
    status: str
    wall_time: float | None = None
    elapsed: float = 0.0
    returncode: int | None = None
    message: str = ""
    log: Path | None = None
    step: int | None = None
    kept: Path | None = None
    worker: str = ""
    host: str = ""
    kernel_cache: str = ""

    @property
    def ok(self) -> bool:
        return self.status in ("complete", "skipped")

    def record(self) -> dict:
        """The case as sweep.json lists it."""
        out = {k: v for k, v in asdict(self).items() if k != "case"}
        out = {k: (str(v) if isinstance(v, Path) else v) for k, v in out.items()}
        return dict(case=self.case.name, overrides=self.case.overrides(), **out)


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


def case_command(case: cases.Case, out: Path, extra_overrides: Sequence[str] = (),
                 arch: str = "cpu", fp: int | str = 32) -> list[str]:
    """The `taichi-sph run` command line of one case (the case's overrides first)."""
    sets = [item for o in (*case.overrides(), *extra_overrides) for item in ("--set", o)]
    return [sys.executable, "-m", "taichi_sph", "run", str(case.scene), *sets, "--arch", str(arch),
            "--fp", str(fp), "--out", str(out), "--force", "--quiet"]


def _own_keys(case: cases.Case) -> list[str]:
    return [o.split("=", 1)[0].strip() for o in case.overrides()]


def _check_extra(extra_overrides: Sequence[str], own_keys: Sequence[str] = MATRIX_KEYS,
                 use: str = "use --velocities / --aerations") -> None:
    """Refuse malformed extra overrides and ones that set the sweep's own keys."""
    for item in extra_overrides:
        section, key, _ = parse_override(item)
        if f"{section}.{key}" in own_keys:
            raise SceneError(f"--set {item}: the sweep sets {section}.{key} itself ({use})")


# --------------------------------------------------------------------------- skipping


def _same_value(recorded, wanted) -> bool:
    if isinstance(wanted, bool) or isinstance(recorded, bool):
        return recorded == wanted
    if isinstance(wanted, (int, float)) and isinstance(recorded, (int, float)):
        return math.isclose(float(recorded), float(wanted), rel_tol=1e-9, abs_tol=1e-12)
    if isinstance(wanted, (list, tuple)) and isinstance(recorded, (list, tuple)):
        return len(wanted) == len(recorded) and all(map(_same_value, recorded, wanted))
    return str(recorded) == str(wanted)


def _stale_keys(scene_values: Mapping, overrides: Sequence[str]) -> list[str]:
    """The overridden keys whose value in the file is not the value asked for."""
    stale = []
    for item in overrides:
        section, key, wanted = parse_override(item)
        name = f"{section}.{key}"
        if name not in scene_values or not _same_value(scene_values[name], wanted):
            stale.append(name)
    return stale


def _existing_state(path: Path, overrides: Sequence[str], arch: str, fp: int | str) -> tuple[str, str]:
    """('complete' | 'interrupted', '') when the file is a complete (or resumable) run of
    these overrides on this backend; otherwise ('missing' | 'incomplete' | 'stale', why)."""
    if not path.exists():
        return "missing", ""
    try:
        with h5py.File(path, "r") as f:
            status = f.attrs.get("status", "")
            status = status.decode() if isinstance(status, bytes) else str(status)
            scene_values = dict(f["scene"].attrs) if "scene" in f else {}
            backend = (str(f.attrs.get("arch", "")), str(f.attrs.get("fp", "")))
    except OSError as exc:
        return "incomplete", f"unreadable ({exc})"
    if status not in ("complete", "interrupted"):
        return "incomplete", f"status {status!r}"
    scene_values = {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in scene_values.items()}
    stale = _stale_keys(scene_values, overrides)
    if backend != (str(arch), str(fp)):
        stale.append(f"backend {backend[0]}/fp{backend[1]}")
    if stale:
        return "stale", "rerun: the file differs in " + ", ".join(stale)
    return status, ""


def _recorded_wall_time(path: Path) -> float | None:
    try:
        with h5py.File(path, "r") as f:
            value = f.attrs.get("wall_time")
    except OSError:
        return None
    return None if value is None else float(value)


def _failure(path: Path | None) -> tuple[str, int | None]:
    """(reason, step) a blown-up run's file records; ('', None) when it records none."""
    if path is None:
        return "", None
    try:
        with h5py.File(path, "r") as f:
            status, step = str(f.attrs.get("status", "")), f.attrs.get("failure_step")
    except OSError:
        return "", None
    reason = status.removeprefix("failed: ") if status.startswith("failed: ") else ""
    return reason, (None if step is None or not reason else int(step))


# --------------------------------------------------------------------------- running


def _plan(case: cases.Case, out_dir: Path, extra_overrides: Sequence[str], redo: bool, arch: str,
          fp: int | str) -> CaseResult | tuple[cluster.Job, str]:
    """A skipped case's result, or the job that runs the case and a note for its result.
    Leaves nothing under the final name that is not a complete run of these overrides."""
    final = out_dir / f"{case.stem}.h5"
    partial = cluster.partial_path(final)
    log = out_dir / f"{case.stem}.log"
    overrides = [*case.overrides(), *extra_overrides]
    state, why = _existing_state(final, overrides, arch, fp)
    if state == "complete" and not redo:
        return CaseResult(case, final, "skipped", wall_time=_recorded_wall_time(final), message="already complete")
    if state == "interrupted":
        # an interrupted file under the final name, from a sweep before files were moved when complete
        cluster.move(final, partial, XDMF)
    elif state in ("stale", "incomplete"):
        final.unlink()
    resume = not redo and _existing_state(partial, overrides, arch, fp)[0] == "interrupted"
    if resume:
        # The file holds a checkpoint of this very case: continue it rather than start over.
        argv = ("-m", "taichi_sph", "run", "--resume", str(partial), "--quiet")
        note = "resumed from its checkpoint"
    else:
        argv = tuple(case_command(case, partial, extra_overrides, arch, fp)[1:])
        note = why if state == "stale" else ""
    return cluster.Job(case.stem, argv, str(log), str(final), XDMF, cpu=arch == "cpu"), note


def _case_result(case: cases.Case, job: cluster.Job, result: cluster.JobResult, note: str) -> CaseResult:
    final = Path(job.final)
    where = dict(worker=result.worker, host=result.host, kernel_cache=result.kernel_cache)
    if result.ok:
        return CaseResult(case, final, "complete", wall_time=_recorded_wall_time(final), elapsed=result.elapsed,
                          returncode=0, message=note, log=Path(job.log), **where)
    kept = Path(result.file) if result.file else None
    reason, step = _failure(kept)
    message = result.message
    if reason:  # a blow-up: the file's reason, not the line that points at the file
        message = f"{cluster.exit_description(result.returncode)}: {reason}"
    if result.status == "interrupted":
        message += " (resumable: run the sweep again)"
    return CaseResult(case, final, "failed", wall_time=_recorded_wall_time(kept) if kept else None,
                      elapsed=result.elapsed, returncode=result.returncode, message=message,
                      log=Path(job.log) if Path(job.log).exists() else None, step=step, kept=kept, **where)


def _write_record(out_dir: Path, results: Sequence[CaseResult | None]) -> None:
    path = out_dir / RECORD
    partial = path.with_name(path.name + ".tmp")
    partial.write_text(json.dumps([r.record() for r in results if r is not None], indent=1, default=float) + "\n")
    os.replace(partial, path)


def run_case(case: cases.Case, out_dir: Path, *, extra_overrides: Sequence[str] = (),
             redo: bool = False, arch: str = "cpu", fp: int | str = 32) -> CaseResult:
    """Run one case in a subprocess of this process, with all this machine's cores (or skip it
    if its file is complete and current); never raises for a failed run."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    planned = _plan(case, out_dir, extra_overrides, redo, arch, fp)
    if isinstance(planned, CaseResult):
        return planned
    job, note = planned
    return _case_result(case, job, cluster.run_job(job), note)


def run_cases(out_dir: str | Path, case_list: Sequence[cases.Case], *, extra_overrides: Sequence[str] = (),
              redo: bool = False, arch: str = "cpu", fp: int | str = 32, scheduler: str = "local",
              jobs: int | None = None, cluster_config: str | Path | None = None,
              on_result: Callable[[CaseResult], None] | None = None, label: str = "sweep") -> list[CaseResult]:
    """Run `case_list` into out_dir on `scheduler` (cluster.session: 'local', an address,
    'slurm' or 'pbs' with cluster_config); return one CaseResult per case, in order.

    jobs: cases at once (local: default the CPUs here, never more than the cases to run).
    on_result is called in this thread as each case ends (skipped ones first). A failed case
    does not stop the others; the progress goes to stderr; out_dir/sweep.json is rewritten as
    each case ends.
    """
    if jobs is not None and jobs < 1:
        raise ValueError(f"jobs = {jobs}: expected at least 1")
    cluster.scheduler_kind(scheduler)  # a bad --scheduler before any file is touched
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [c.stem for c in case_list]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"two cases are named {twice[0]}: their files would overwrite each other")
    results: list[CaseResult | None] = [None] * len(case_list)
    todo: list[tuple[int, cluster.Job, str]] = []
    for k, case in enumerate(case_list):
        planned = _plan(case, out_dir, extra_overrides, redo, arch, fp)
        if isinstance(planned, CaseResult):
            results[k] = planned
            if on_result is not None:
                on_result(planned)
        else:
            todo.append((k, *planned))
    _write_record(out_dir, results)

    def ended(i: int, outcome: cluster.JobResult) -> None:
        k, job, note = todo[i]
        results[k] = _case_result(case_list[k], job, outcome, note)
        _write_record(out_dir, results)
        if on_result is not None:
            on_result(results[k])

    cases.run_set(label, [job for _, job, _ in todo], scheduler=scheduler, workers=jobs,
                  default_workers=os.cpu_count() or 1, cluster_config=cluster_config, on_result=ended)
    return results


def _check_scene(scene: str | Path) -> Path:
    """The scene file: a .toml path, or a shipped scene's name (plate3d), as `run` takes it."""
    return catalogue.resolve(scene)


def run_matrix(out_dir: str | Path, velocities: Iterable[float] = SEED_VELOCITIES,
               aerations: Iterable[float] = SEED_AERATIONS, jobs: int | None = None, redo: bool = False,
               extra_overrides: Sequence[str] = (), arch: str = "cpu", fp: int | str = 32, *,
               scene: str | Path = DEFAULT_SCENE, sound_speeds: Mapping[float, float] | None = None,
               on_result: Callable[[CaseResult], None] | None = None, scheduler: str = "local",
               cluster_config: str | Path | None = None) -> list[CaseResult]:
    """Run every velocity x aeration case of `scene` into out_dir (run_cases); one CaseResult
    per case, in matrix order. sound_speeds maps aeration fraction -> c0 (default: the seed's,
    from the reference table). Raises ValueError / SceneError for a bad matrix or override."""
    extra_overrides = list(extra_overrides)
    _check_extra(extra_overrides)
    matrix = matrix_cases(velocities, aerations, sound_speeds, _check_scene(scene))
    return run_cases(out_dir, matrix, extra_overrides=extra_overrides, redo=redo, arch=arch, fp=fp,
                     scheduler=scheduler, jobs=jobs, cluster_config=cluster_config, on_result=on_result)


def run_grid(out_dir: str | Path, grid: Sequence[str], jobs: int | None = None, redo: bool = False,
             extra_overrides: Sequence[str] = (), arch: str = "cpu", fp: int | str = 32, *,
             scene: str | Path = DEFAULT_SCENE, on_result: Callable[[CaseResult], None] | None = None,
             scheduler: str = "local", cluster_config: str | Path | None = None) -> list[CaseResult]:
    """Run the cartesian product of `grid` ('KEY=V1,V2,...' strings) on `scene` into out_dir
    (run_cases). Every case's scene is loaded first, so a bad key or value is refused (SceneError
    naming it) before anything runs."""
    extra_overrides = list(extra_overrides)
    points = grid_cases(grid, _check_scene(scene))
    _check_extra(extra_overrides, _own_keys(points[0]), "it is a --grid key")
    for case in points:
        case.load_scene(extra_overrides)
    return run_cases(out_dir, points, extra_overrides=extra_overrides, redo=redo, arch=arch, fp=fp,
                     scheduler=scheduler, jobs=jobs, cluster_config=cluster_config, on_result=on_result)


# --------------------------------------------------------------------------- command line


def _number_list(option: str, text: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UsageError(f"{option} {text}: expected numbers separated by commas, e.g. 4,5,7") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise UsageError(f"{option} {text}: expected numbers separated by commas, e.g. 4,5,7")
    return values


def add_parser(subparsers) -> None:
    """Register `taichi-sph sweep OUT_DIR [--grid KEY=V1,V2 ...] [--jobs N] [--scheduler ...] [--redo] ...`."""
    q = subparsers.add_parser("sweep", help="run the seed's velocity x aeration matrix of plate2d, or a --grid")
    q.add_argument("out_dir", metavar="OUT_DIR", help="directory for the run files (<scene>_V<V>_a<percent>.h5)")
    q.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="run the cartesian product of these values instead of the matrix (repeatable), "
                        "e.g. --grid plate.velocity=4,5 --grid resolution.dx=0.02,0.01")
    cluster.add_options(q, "the number of CPUs")
    q.add_argument("--redo", action="store_true", help="rerun cases whose file is already complete")
    q.add_argument("--velocities", default=None,
                   help=f"plate speeds in m/s (default {','.join(_number(v) for v in SEED_VELOCITIES)})")
    q.add_argument("--aerations", default=None,
                   help="air volume fractions, each with the seed's c0 (default "
                        f"{','.join(_number(a) for a in SEED_AERATIONS)})")
    q.add_argument("--scene", default=str(DEFAULT_SCENE),
                   help="a shipped scene's name (plate3d) or a scene file (default plate2d)")
    q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override passed to every case, e.g. --set resolution.dx=0.02 (repeatable)")
    q.add_argument("--arch", default="cpu", help="cpu | cuda | vulkan | metal | gpu (default cpu)")
    q.add_argument("--fp", default="32", help="float precision: 32 or 64 (default 32)")


def _result_line(result: CaseResult) -> str:
    wall = "" if result.wall_time is None else f", run loop {result.wall_time:.1f} s"
    took = f" in {result.elapsed:.1f} s" if result.elapsed else ""
    note = f": {result.message}" if result.message else ""
    return f"{result.file.name}: {result.status}{took}{wall}{note}"


def cmd_sweep(args) -> int:
    """Run the matrix or the grid, print a line per case as it ends and a summary; exit 1 if any failed."""
    backend.parse_fp(args.fp)
    backend.check_arch(args.arch)
    cluster.check_options(args)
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
            velocities = _number_list("--velocities", args.velocities or ",".join(map(str, SEED_VELOCITIES)))
            aerations = _number_list("--aerations", args.aerations or ",".join(map(str, SEED_AERATIONS)))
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
