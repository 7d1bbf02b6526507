"""`taichi-sph study OUT_DIR`: discretisation error against cost, for both numerics presets.

For each case, numerics preset (config.scene.PRESETS, `numerics.preset=P` added to the case's
overrides), spacing dx, smoothing ratio h/dx and sound speed c0, one Simulation runs in a
process of its own, on Dask or the local pool (cases.run_calls; `--jobs 1` by default, one case
at a time with all the cores, since the wall times are the study's result), and its wall time is taken without
the first step of each kernel variant (which compiles it; study.timed_wall). The presets run
alternately at each dx, so that the two curves' timings are taken close together in time on a
shared machine. Each run gives several measures (analysis/run_measures.py: MEASURES), each with its
discretisation error:

- ``piston`` (scenes/piston2d.toml, V and c0 of the scene), against the first-order theory
  rho0 c0 V (1 + 2V/c0) (series.acoustic_theory):
  ``plateau``, the mean of the probe 'plate' over t in [end/4, end];
  ``front z075`` and ``front z040``, the largest pressure at the fixed probes 0.25 m and 0.6 m
  below the surface as the front passes (front_peak): the ringing behind the front.
- ``plate`` (scenes/plate2d.toml at V = 4 m/s, pure water, end = 0.002 s, the impact), at P2:
  ``acoustic mean``, the mean over the acoustic phase (series.acoustic_check, the relief from
  the plate's edges at half its width, as `taichi-sph report` does) against the same theory;
  ``P2 peak``, the largest P2 pressure inside series.impact_window, against its Richardson
  extrapolation from the three finest resolutions (richardson). Beside it, as the model's
  error, its distance to the FROTH experiment's P2 peak (16.98 bar, the seed's Table 1, read
  from the reference tables where they are present): the discretisation error says what
  refining would still change, the model's error what it cannot.

Each row also gets the spread: the relative difference of its value from the one at the
finest dx of the same curve (case, preset, measure, h/dx, c0). Written: OUT_DIR/study.csv,
OUT_DIR/study.md (the rows, the extrapolations and which preset dominates) and OUT_DIR/study.png
(|error| against wall time, log-log, a panel per measure, a curve per preset, points labelled by
dx). Each run's row is kept in OUT_DIR/cases/<stem>.json (with its log beside it), so a rerun
with the same options takes the rows already made and runs only the others (--redo runs them all).

This module holds the cases (CaseSpec, the scenes' overrides), how each run is measured from
its probe series (measure), running them (run_study: each run_case in a process of its own,
case_row) and the command (add_parser, cmd_study). From the run rows to the table and its
outputs (study.csv, study.md, study.png) is studies/study_report.py's.
"""

from __future__ import annotations

import math
import sys
import time as clock
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from taichi_sph.analysis import series
from taichi_sph.analysis.reference_tables import load_reference
from taichi_sph.analysis.run_measures import (
    FRONT_ARRIVAL,
    MEASURES,
    PISTON_FROM,
    PISTON_FRONT_PROBES,
    PISTON_PROBE,
    PLATE_PROBE,
    measure,
)
from taichi_sph.config.scene import PRESETS
from taichi_sph.errors import EXIT_INTERRUPTED, UsageError
from taichi_sph.platform import awake
from taichi_sph.studies import cases
from taichi_sph.studies.study_report import measure_rows, write_outputs
from taichi_sph.units import PA_PER_BAR

CASES = ("piston", "plate")
CASES_DIR = "cases"  # OUT_DIR/cases: a JSON row and a log per run
SCENES = {"piston": "piston2d", "plate": "plate2d"}
PLATE_VELOCITY = 4.0  # m/s
PLATE_END = 0.002  # s: the impact, before the floor's echo and the cavitation
PLATE_EXPERIMENT_BAR = 16.98  # FROTH P2 peak at V = 4 m/s, pure water (seed Table 1)
def plate_reference_pa() -> tuple[float, str]:
    """The experiment's P2 peak at V = 4 m/s, pure water (Pa), and where it came from."""
    try:
        tables = load_reference()
        row = tables.peak(0.0, PLATE_VELOCITY, PLATE_PROBE)
        if row is not None and row.experiment_bar:
            return row.experiment_bar * PA_PER_BAR, str(tables.directory)
    except (OSError, ValueError):  # ReferenceDataError is a ValueError
        pass
    return PLATE_EXPERIMENT_BAR * PA_PER_BAR, "built-in value (reference tables not found)"


@dataclass
class CaseSpec(cases.Case):
    """One run of the study: `case` (piston or plate, its scene SCENES[case]) at spacing dx
    with the numerics `preset`."""

    case: str
    dx: float
    h_over_dx: float | None  # None: the scene's
    c0: float | None  # None: the scene's
    end: float | None  # None: the case's default
    preset: str = "seed"
    levels: int = 1  # resolution.levels: dx near the plate, doubled at each level outward

    @property
    def name(self) -> str:
        return self.case

    @property
    def scene(self) -> str:
        return SCENES[self.case]

    @property
    def stem(self) -> str:
        """The stem of the run's row and log: piston_seed_dx0.04, plate_accurate_dx0.02_h2_c01480, ..."""
        parts = [f"{self.case}_{self.preset}_dx{self.dx:g}"]
        parts += [f"{label}{value:g}" for label, value in (("h", self.h_over_dx), ("c0", self.c0), ("end", self.end))
                  if value is not None]
        if self.levels > 1:
            parts.append(f"lv{self.levels}")
        return "_".join(parts)

    def overrides(self) -> list[str]:
        out = [f"numerics.preset={self.preset}", f"resolution.dx={self.dx!r}"]
        if self.case == "plate":
            out += [f"plate.velocity={PLATE_VELOCITY!r}", "fluid.aeration=0.0",
                    f"time.end={self.end if self.end is not None else PLATE_END!r}"]
        elif self.end is not None:
            out.append(f"time.end={self.end!r}")
        if self.h_over_dx is not None:
            out.append(f"resolution.h_over_dx={self.h_over_dx!r}")
        if self.c0 is not None:
            out.append(f"fluid.c0={self.c0!r}")
        if self.levels > 1:
            out.append(f"resolution.levels={self.levels}")
        if self.case == "piston":
            height = piston_height(self)
            if height is not None:
                out.append(f"tank.height={height!r}")
        return out


def piston_height(spec: CaseSpec) -> float | None:
    """A taller tank where the piston scene's (1.1 m) leaves no kernel support above the
    plate at this dx (dx = 0.04 needs 1.14 m); None where the scene's is enough. Gravity is
    off in the piston scene and the plate spans the tank, so the air above is inert."""
    from taichi_sph.platform.tomlcompat import tomllib

    raw = tomllib.loads(spec.scene_path().read_text())
    h_over_dx = spec.h_over_dx if spec.h_over_dx is not None else raw.get("resolution", {}).get("h_over_dx", 1.3)
    plate = raw.get("plate", {})
    top = raw["tank"]["water_depth"] + plate.get("gap", 0.0) + plate.get("thickness", 0.0)
    need = top + 2 * h_over_dx * spec.dx + spec.dx
    return math.ceil(need * 100) / 100 if need >= raw["tank"]["height"] else None


def timed_wall(durations: list[float], kinds: list) -> tuple[float, float]:
    """Wall time of a run without kernel compilation, and the compilation time.

    The step compiles on its first use of each variant (kinds[i]: which variant step i was,
    e.g. with or without the Shepard filter). Each such first step is replaced by the median
    of the other steps of its kind (of all other steps where it is the only one of its kind;
    left out where it is the only step). compile_s is what the replacement removed."""
    if len(durations) != len(kinds):
        raise ValueError(f"durations and kinds differ in length ({len(durations)} and {len(kinds)})")
    first: dict = {}
    for i, k in enumerate(kinds):
        first.setdefault(k, i)
    compiled = set(first.values())
    rest = [d for i, d in enumerate(durations) if i not in compiled]
    wall, compile_s = float(sum(rest)), 0.0
    for k, i in first.items():
        same = [d for j, d in enumerate(durations) if kinds[j] == k and j not in compiled]
        pool = same or rest
        stand_in = float(np.median(pool)) if pool else 0.0
        wall += stand_in
        compile_s += durations[i] - stand_in
    return wall, compile_s


# --------------------------------------------------------------------------- running



def _probes_needed(case: str) -> tuple[str, ...]:
    return (PISTON_PROBE, *PISTON_FRONT_PROBES) if case == "piston" else (PLATE_PROBE,)


def _run_row(spec: CaseSpec, s, plate_reference: float | None, **numbers) -> dict:
    """A run's row: the spec's and scene's numbers, the theory and (plate) the experiment, and `numbers`."""
    experiment = math.nan
    if spec.case == "plate":
        experiment = plate_reference if plate_reference is not None else plate_reference_pa()[0]
    return dict(case=spec.case, preset=s.numerics.preset, dx=s.resolution.dx, h_over_dx=s.resolution.h_over_dx,
                c0=s.c0, levels=s.levels, theory=series.acoustic_theory(s.fluid.rho0, s.c0, s.plate.velocity),
                experiment=experiment, **numbers)


def run_case(spec: CaseSpec, extra: list[str] = (), plate_reference: float | None = None) -> dict:
    """Run one case on the current backend (call backend.init first); return its row (see measure_rows)."""
    import taichi as ti

    from taichi_sph.sph import levels
    from taichi_sph.sph.solver import BlowUp

    s = spec.load_scene(extra)
    names = [pr.name for pr in s.probes]
    missing = [n for n in _probes_needed(spec.case) if n not in names]
    if missing:
        raise UsageError(f"case {spec.case}: the scene has no probe {', '.join(map(repr, missing))} "
                         f"(probes: {', '.join(names)})")
    end = s.time.end
    sim = levels.simulation(s)
    times, values, status = [], [], "ok"

    def take():
        t, v = sim.take_probe_rows()
        times.append(t)
        values.append(v)

    durations, kinds = [], []
    try:
        while sim.time < end:
            if sim.probe_rows == sim.probes.chunk:
                take()
            kinds.append(sim.shepard_due())
            start = clock.perf_counter()
            sim.step()  # reads dt and the health flags back: the step has finished on the device
            durations.append(clock.perf_counter() - start)
        ti.sync()
    except BlowUp as exc:
        status = f"blow-up: {exc}"
        kinds = kinds[:len(durations)]
    wall, compile_s = timed_wall(durations, kinds)
    take()
    t, p = np.concatenate(times), np.concatenate(values)
    if status == "ok":
        measured, problems = measure(spec.case, t, {n: p[:, k] for k, n in enumerate(names)}, s)
    else:  # a blown-up run's series says nothing about the discretisation error
        measured, problems = {m: math.nan for m in MEASURES[spec.case]}, {}
    return _run_row(spec, s, plate_reference, particles=sim.counts()["fluid"], steps=sim.step_count, wall_s=wall,
                    compile_s=compile_s, values=measured, problems=problems, status=status)


def case_row(spec: dict, extra: list[str], arch: str, fp: int, keep_awake: str,
             plate_reference: float | None) -> dict:
    """One case in this process (the process of its cluster.call_job): the backend, then run_case."""
    awake.start_backend(arch, fp, keep_awake)
    return run_case(CaseSpec(**spec), extra, plate_reference)


def _failed_row(spec: CaseSpec, extra: list[str], plate_reference: float | None, message: str) -> dict:
    """The row of a run whose process failed: its scene's numbers, no values, the reason."""
    return _run_row(spec, spec.load_scene(extra), plate_reference, particles=0, steps=0, wall_s=math.nan,
                    compile_s=math.nan, values={m: math.nan for m in MEASURES[spec.case]}, problems={},
                    status=f"failed: {message}")


def run_study(specs: list[CaseSpec], extra: list[str] = (), on_row=None, *, out_dir: str | Path,
              arch: str = "cpu", fp: int = 32, keep_awake: str = "off", scheduler: str = "local",
              jobs: int | None = None,
              cluster_config: str | Path | None = None, redo: bool = False) -> list[dict]:
    """Run every spec, each in its own process on `scheduler` (cases.run_calls), `jobs` at a
    time (default 1; on slurm / pbs a worker per case); the run rows (run_case) in spec order.
    A row kept in out_dir/cases from an earlier run with the same inputs is taken as it is
    (unless redo). on_row(row, kept) is called as each row is made (kept False) or found
    (kept True). measure_rows turns the run rows into the study's table."""
    extra = list(extra)
    reference = plate_reference_pa()[0] if any(sp.case == "plate" for sp in specs) else None
    calls = [(spec.stem, "taichi_sph.studies.study:case_row",
              dict(spec=asdict(spec), extra=extra, arch=arch, fp=int(fp), keep_awake=keep_awake,
                   plate_reference=reference)) for spec in specs]
    return cases.run_calls("study", calls, Path(out_dir) / CASES_DIR, redo=redo, cpu=arch == "cpu",
                           failed=lambda k, r: _failed_row(specs[k], extra, reference, r.message or "no row written"),
                           on_row=None if on_row is None else lambda k, row, kept: on_row(row, kept),
                           scheduler=scheduler, workers=jobs, cluster_config=cluster_config)


# --------------------------------------------------------------------------- command line


def _names(option: str, text: str, allowed) -> list[str]:
    names = [x.strip() for x in text.split(",") if x.strip()]
    bad = [n for n in names if n not in allowed]
    if not names or bad:
        raise UsageError(f"{option} {text}: expected a comma-separated subset of {','.join(allowed)}")
    return list(dict.fromkeys(names))


def specs_from_args(args) -> list[CaseSpec]:
    """Validate the options; the runs in order: case, then h/dx, then c0, then dx coarse to
    fine, then the presets (alternating at each dx, so that both curves are timed under the
    same load)."""
    dxs = sorted(set(cases.number_list("--dx", args.dx, "0.04,0.02", positive=True)), reverse=True)
    names = _names("--cases", args.cases, CASES)
    presets = _names("--presets", getattr(args, "presets", ",".join(PRESETS)), tuple(PRESETS))
    chosen = [s for s in args.set if s.split("=", 1)[0].strip() == "numerics.preset"]
    if chosen:
        raise UsageError(f"--set {chosen[0]}: the study runs each preset of --presets (default "
                         f"{','.join(PRESETS)}); choose them there")
    hs = cases.number_list("--h-over-dx", args.h_over_dx, "0.04,0.02", positive=True) if args.h_over_dx else [None]
    c0s = cases.number_list("--c0", args.c0, "0.04,0.02", positive=True) if args.c0 else [None]
    end = getattr(args, "end", None)
    if end is not None and not (math.isfinite(end) and end > 0):
        raise UsageError(f"--end {end}: expected a positive time in seconds")
    levels = _levels(getattr(args, "levels", "1"))
    return [CaseSpec(case, dx, h, c0, end, preset, lv)
            for case in names for h in hs for c0 in c0s for lv in levels for dx in dxs for preset in presets]


def _levels(text: str) -> list[int]:
    """--levels: resolution.levels values, comma-separated positive integers."""
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        values = []
    if not values or min(values) < 1:
        raise UsageError(f"--levels {text}: expected comma-separated positive integers, e.g. 1,3")
    return list(dict.fromkeys(values))


def add_parser(subparsers) -> None:
    """Register `taichi-sph study OUT_DIR [--dx] [--cases] [--presets] [--h-over-dx] [--c0] [--end] [--set] ...`."""
    q = subparsers.add_parser("study", help="discretisation error against wall time over resolutions, for both "
                                            "numerics presets (piston, plate impact)")
    q.add_argument("out_dir", metavar="OUT_DIR", help="directory for study.csv, study.md and study.png")
    q.add_argument("--dx", default="0.04,0.02,0.01", help="particle spacings, comma-separated (default 0.04,0.02,0.01)")
    q.add_argument("--cases", default="piston,plate", help="piston and/or plate, comma-separated (default both)")
    q.add_argument("--presets", default=",".join(PRESETS),
                   help=f"numerics presets, comma-separated (default {','.join(PRESETS)})")
    q.add_argument("--h-over-dx", dest="h_over_dx", default=None,
                   help="smoothing ratios h/dx, comma-separated (default: each scene's)")
    q.add_argument("--c0", default=None, help="sound speeds (m/s), comma-separated (default: each scene's)")
    q.add_argument("--levels", default="1",
                   help="resolution.levels values, comma-separated: each a curve of its own (default 1: uniform)")
    q.add_argument("--end", type=float, default=None,
                   help="end time (s) for every case (default: piston the scene's, plate 0.002)")
    q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key in every run (repeatable; it wins over the preset's keys)")
    cases.add_options(q, "1, so that no two timed cases share the cores", redo="row is already in OUT_DIR/cases")


def study_notes(rows: list[dict], arch: str, fp: str, jobs: int | None) -> list[str]:
    """What the Markdown says above its table: backend, timing and each measure's definition."""
    notes = [f"Backend {arch}, f{fp}. Wall time excludes the first step of each kernel variant "
             "(its compilation; study.timed_wall)."]
    if (jobs or 1) > 1:
        notes.append(f"{jobs} cases ran at a time, sharing the cores: their wall times are not those of a case alone.")
    cases_ran = {r["case"] for r in rows}
    if "piston" in cases_ran:
        notes.append(f"piston, against rho0 c0 V (1 + 2V/c0): plateau = mean of probe '{PISTON_PROBE}' over "
                     f"[{PISTON_FROM:g} end, end]; front = largest pressure at the fixed probe from the front's "
                     f"arrival ({FRONT_ARRIVAL:g} of theory) until the floor's echo can return.")
    if "plate" in cases_ran:
        notes.append(f"plate (V = {PLATE_VELOCITY:g} m/s, pure water, probe {PLATE_PROBE}): acoustic mean = "
                     "series.acoustic_check's mean against rho0 c0 V (1 + 2V/c0); P2 peak = largest pressure in "
                     "series.impact_window against its Richardson extrapolation; the model's error is the P2 peak "
                     f"against the experiment ({plate_reference_pa()[1]}).")
    notes.append("spread: relative difference from the finest dx of the same case, preset, measure, h/dx and c0.")
    return [f"{n}  " for n in notes]


def cmd_study(args) -> int:
    cases.check_options(args)
    specs = specs_from_args(args)
    out_dir = Path(args.out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"OUT_DIR {out_dir}: exists and is not a directory")
    for spec in specs:
        spec.load_scene(list(args.set))  # every run's scene refused here, naming the key, before any runs

    def line(r, kept):
        print(f"{r['case']:>6} {r['preset']:<8} dx {r['dx']:<6g} h/dx {r['h_over_dx']:<4g} c0 {r['c0']:<6g} "
              f"{r['particles']:>7} particles {r['steps']:>6} steps {r['wall_s']:8.2f} s  {r['status']}"
              + ("  (kept from an earlier run; --redo reruns it)" if kept else ""), flush=True)

    jobs = getattr(args, "jobs", None)
    try:
        runs = run_study(specs, list(args.set), on_row=line, out_dir=out_dir, arch=args.arch, fp=int(args.fp),
                         keep_awake=args.keep_awake, scheduler=getattr(args, "scheduler", "local"), jobs=jobs,
                         cluster_config=getattr(args, "cluster_config", None), redo=getattr(args, "redo", False))
    except KeyboardInterrupt:
        print("study: interrupted; run it again to finish (the rows already made are kept)", file=sys.stderr)
        return EXIT_INTERRUPTED
    rows = measure_rows(runs)
    paths = write_outputs(rows, out_dir, study_notes(rows, args.arch, args.fp, jobs))
    failed = [r for r in runs if str(r.get("status", "")).startswith("failed")]
    print(f"wrote {paths['csv']}, {paths['md']}, {paths['png']}"
          + (f"; {len(failed)} failed (see {out_dir / CASES_DIR}/*.log)" if failed else ""))
    return 1 if failed else 0
