"""`taichi-sph study OUT_DIR`: discretisation error against cost, for both numerics presets.

For each case, numerics preset (config.scene.PRESETS, `numerics.preset=P` added to the case's
overrides), spacing dx, smoothing ratio h/dx and sound speed c0, one Simulation runs in a
process of its own on a Dask worker (cluster.py; `--jobs 1` by default, one case at a time with
all the cores, since the wall times are the study's result), and its wall time is taken without
the first step of each kernel variant (which compiles it; study.timed_wall). The presets run
alternately at each dx, so that the two curves' timings are taken close together in time on a
shared machine. Each run gives several measures (MEASURES), each with its discretisation error:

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
"""

from __future__ import annotations

import csv
import math
import sys
import time as clock
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from taichi_sph.analysis import series
from taichi_sph.config.scene import PRESETS
from taichi_sph.errors import EXIT_INTERRUPTED, UsageError
from taichi_sph.platform import awake, backend
from taichi_sph.studies import cases, cluster
from taichi_sph.studies.reference import load_reference
from taichi_sph.studies.tables import markdown_table
from taichi_sph.units import PA_PER_BAR

CASES = ("piston", "plate")
SCENES = {"piston": "piston2d", "plate": "plate2d"}
PLATE_VELOCITY = 4.0  # m/s
PLATE_END = 0.002  # s: the impact, before the floor's echo and the cavitation
PLATE_PROBE = "P2"
PLATE_EXPERIMENT_BAR = 16.98  # FROTH P2 peak at V = 4 m/s, pure water (seed Table 1)
PISTON_PROBE = "plate"
PISTON_FRONT_PROBES = ("z075", "z040")  # fixed probes 0.25 m and 0.6 m below the surface
PISTON_FROM = 0.25  # the plateau is averaged over [PISTON_FROM * end, end]
FRONT_ARRIVAL = 0.5  # the front has reached a fixed probe when it reads this fraction of theory
# Each case's measures; the P2 peak's reference is its Richardson extrapolation, every other's
# the acoustic theory. Only the P2 peak has an experiment to give the model's error against.
PEAK = "P2 peak"
MEASURES = {"piston": ("plateau", "front z075", "front z040"), "plate": ("acoustic mean", PEAK)}
EXTRAPOLATED = {("plate", PEAK)}
# Two finest values closer than this (relative) are taken as converged: about 100 float32
# epsilons, below which a difference is the f32 solver's rounding rather than the resolution's.
CONVERGED = 1e-5
CASES_DIR = "cases"  # OUT_DIR/cases: a JSON row and a log per run
COLUMNS = ("case", "preset", "measure", "dx", "h_over_dx", "c0", "particles", "steps", "wall_s", "compile_s",
           "value", "reference", "reference_is", "order", "error", "experiment", "model_error", "spread", "status")


# --------------------------------------------------------------------------- pure bookkeeping


def spread(values_by_dx: dict[float, float]) -> dict[float, float]:
    """Relative difference of each value from the one at the finest (smallest) dx:
    (v - v_finest) / v_finest; 0 for the finest itself. NaN where v or v_finest is not finite
    or v_finest is 0. An empty dict gives an empty dict."""
    if not values_by_dx:
        return {}
    finest = values_by_dx[min(values_by_dx)]
    out = {}
    for dx, v in values_by_dx.items():
        ok = math.isfinite(v) and math.isfinite(finest) and finest != 0
        out[dx] = (v - finest) / finest if ok else math.nan
    return out


@dataclass(frozen=True)
class Extrapolation:
    """A Richardson extrapolation: `value` f*, the observed `order` p and the refinement
    `ratio` r; where p is undefined, order is NaN, value is the finest dx's and `note` says why."""

    value: float
    order: float
    ratio: float
    note: str = ""

    @property
    def defined(self) -> bool:
        return math.isfinite(self.order)


def richardson(values_by_dx: dict[float, float], converged: float = CONVERGED) -> Extrapolation:
    """Richardson extrapolation from the three finest resolutions of `values_by_dx`.

    With f1, f2, f3 the values at h1 < h2 < h3 and a constant ratio r = h2 / h1 = h3 / h2, the
    observed order is p = log(|f3 - f2| / |f2 - f1|) / log(r) and f* = f1 + (f1 - f2) / (r^p - 1):
    exact for f = f* + C h^p. The order is undefined (NaN; f* = f1, and the note says why) with
    fewer than three finite values, ratios that differ, |f2 - f1| <= converged |f1| (the two
    finest agree: already converged), a sequence that changes direction (non-monotone) or
    one whose finest change is not smaller than the coarser (p <= 0: not converging)."""
    dxs = sorted(values_by_dx)[:3]
    finest = values_by_dx[dxs[0]] if dxs else math.nan
    if len(dxs) < 3:
        return Extrapolation(finest, math.nan, math.nan, f"{len(dxs)} resolution(s), three needed")
    (h1, h2, h3), (f1, f2, f3) = dxs, [values_by_dx[h] for h in dxs]
    if not all(math.isfinite(f) for f in (f1, f2, f3)):
        return Extrapolation(finest, math.nan, math.nan, "a value of the three finest resolutions is missing")
    ratio = h2 / h1
    if not math.isclose(h3 / h2, ratio, rel_tol=1e-6):
        return Extrapolation(f1, math.nan, math.nan,
                             f"refinement ratios differ ({h3 / h2:.4g} and {ratio:.4g}), one ratio needed")
    fine, coarse = f1 - f2, f2 - f3
    if abs(fine) <= converged * abs(f1):
        return Extrapolation(f1, math.nan, ratio, f"converged: the two finest differ by {_rel(fine, f1)}")
    if fine * coarse < 0:
        return Extrapolation(f1, math.nan, ratio, f"non-monotone: changes {_rel(-coarse, f3)} then "
                                                  f"{_rel(-fine, f2)} towards the finest")
    order = math.log(abs(coarse) / abs(fine)) / math.log(ratio) if coarse != 0 else -math.inf
    if order <= 0:
        return Extrapolation(f1, math.nan, ratio, f"not converging: changes {_rel(-coarse, f3)} then "
                                                  f"{_rel(-fine, f2)} towards the finest (observed order {order:.3g})")
    return Extrapolation(f1 + fine / (ratio ** order - 1), order, ratio)


def _rel(change: float, base: float) -> str:
    return f"{100 * change / base:+.3g} %" if base else f"{change:+.3g}"


def _error(value: float, reference: float) -> float:
    if not (math.isfinite(value) and math.isfinite(reference)) or reference == 0:
        return math.nan
    return series.relative_error(value, reference)


def _curve(row: dict) -> tuple:
    """The curve a measure row belongs to: (case, preset, measure, h/dx, c0)."""
    return row["case"], row["preset"], row["measure"], float(row["h_over_dx"]), float(row["c0"])


def measure_rows(runs: list[dict]) -> list[dict]:
    """One row per run and measure (MEASURES[case]) with the reference, the discretisation
    error against it and, for the P2 peak, the model's error against the experiment; a
    curve's rows together, coarse to fine (by case and preset as they first come in `runs`,
    then measure, h/dx, c0 and dx).

    `runs` are the rows of run_case: case, preset, dx, h_over_dx, c0, particles, steps, wall_s,
    compile_s, status, theory, experiment, values {measure: value} and problems {measure:
    reason}. The reference is the theory, or for a measure in EXTRAPOLATED the Richardson value
    of its curve (reference_is "Richardson", and its order; "finest dx" where the order is
    undefined). error = (value - reference) / reference; experiment the run's for the P2 peak
    (NaN for the others) and model_error = (value - experiment) / experiment; spread as
    spread() over the curve; NaN where undefined. `runs` is left alone."""
    rows = []
    for run in runs:
        for m in MEASURES[run["case"]]:
            problem = run.get("problems", {}).get(m)
            status = run["status"] if not problem else f"{run['status']} ({m}: {problem})"
            rows.append(dict(case=run["case"], preset=run["preset"], measure=m, dx=run["dx"],
                             h_over_dx=run["h_over_dx"], c0=run["c0"], particles=run["particles"],
                             steps=run["steps"], wall_s=run["wall_s"], compile_s=run["compile_s"],
                             value=float(run["values"].get(m, math.nan)), reference=float(run["theory"]),
                             reference_is="theory", order=math.nan,
                             experiment=float(run.get("experiment", math.nan)) if m == PEAK else math.nan,
                             status=status))
    curves: dict[tuple, dict[float, float]] = {}
    for r in rows:
        curves.setdefault(_curve(r), {})[float(r["dx"])] = r["value"]
    spreads = {key: spread(values) for key, values in curves.items()}
    fits = {key: richardson(values) for key, values in curves.items() if (key[0], key[2]) in EXTRAPOLATED}
    for r in rows:
        key = _curve(r)
        if key in fits:
            fit = fits[key]
            r.update(reference=fit.value, reference_is="Richardson" if fit.defined else "finest dx", order=fit.order)
        r["error"] = _error(r["value"], r["reference"])
        r["model_error"] = _error(r["value"], r["experiment"])
        r["spread"] = spreads[key][float(r["dx"])]
    first_case = {c: k for k, c in reversed(list(enumerate(r["case"] for r in rows)))}
    first_preset = {p: k for k, p in reversed(list(enumerate(r["preset"] for r in rows)))}
    rows.sort(key=lambda r: (first_case[r["case"]], MEASURES[r["case"]].index(r["measure"]),
                             first_preset[r["preset"]], float(r["h_over_dx"]), float(r["c0"]), -float(r["dx"])))
    return rows


def extrapolations(rows: list[dict]) -> list[dict]:
    """Per curve of a measure in EXTRAPOLATED (rows from measure_rows): its values coarse to
    fine, the Richardson fit and the fit's distance to the experiment (the model's error once
    the discretisation's is taken out)."""
    curves: dict[tuple, list[dict]] = {}
    for r in rows:
        if (r["case"], r["measure"]) in EXTRAPOLATED:
            curves.setdefault(_curve(r), []).append(r)
    out = []
    for key, members in curves.items():
        values = {float(r["dx"]): r["value"] for r in members}
        fit = richardson(values)
        dxs = sorted(values, reverse=True)
        out.append(dict(case=key[0], preset=key[1], measure=key[2], h_over_dx=key[3], c0=key[4], dxs=dxs,
                        values=[values[dx] for dx in dxs], fit=fit,
                        model_error=_error(fit.value, members[0]["experiment"])))
    return out


def dominated(better: list[tuple[float, float]], worse: list[tuple[float, float]]) -> int:
    """How many (wall, |error|) points of `worse` some point of `better` dominates: at most the
    same wall time and at most the same error. Points with a non-finite coordinate count as
    neither dominating nor dominated."""
    ok = [(w, e) for w, e in better if math.isfinite(w) and math.isfinite(e)]
    return sum(1 for w, e in worse if math.isfinite(w) and math.isfinite(e)
               and any(bw <= w and be <= e for bw, be in ok))


def dominance(rows: list[dict], better: str = "accurate", worse: str = "seed") -> list[dict]:
    """Per (case, measure, h/dx, c0) where both presets ran: how many of `worse`'s points
    `better` dominates (dominated) and the other way round, over the discretisation errors."""
    points: dict[tuple, dict[str, list[tuple[float, float]]]] = {}
    for r in rows:
        case, preset, m, h, c0 = _curve(r)
        points.setdefault((case, m, h, c0), {}).setdefault(preset, []).append((r["wall_s"], abs(r["error"])))
    out = []
    for (case, m, h, c0), by_preset in points.items():
        if better in by_preset and worse in by_preset:
            b, w = by_preset[better], by_preset[worse]
            out.append(dict(case=case, measure=m, h_over_dx=h, c0=c0, better=better, worse=worse,
                            dominated=dominated(b, w), of=len(w), back=dominated(w, b), of_back=len(b)))
    return out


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


def piston_value(t: np.ndarray, p: np.ndarray, end: float) -> float:
    """Mean of the plate probe's samples with PISTON_FROM * end < t < end (as tests/test_physics)."""
    window = (t > PISTON_FROM * end) & (t < end)
    return float(np.mean(p[window])) if window.any() else math.nan


def front_peak(t: np.ndarray, p: np.ndarray, theory: float, c0: float, height: float) -> float:
    """Largest sample of a fixed probe `height` above the floor while the piston's front passes:
    from its arrival (p first reaches FRONT_ARRIVAL * theory) until the floor's echo can be
    back, 2 height / c0 later. ValueError when the front never reaches the probe."""
    arrival = series.contact_time(t, p, FRONT_ARRIVAL * theory)
    window = (t >= arrival) & (t <= arrival + 2.0 * height / c0)
    return float(np.max(p[window], initial=np.interp(arrival, t, p)))


def plate_value(t: np.ndarray, p: np.ndarray, rho0: float, c0: float, v: float, depth: float) -> float:
    """Largest sample inside series.impact_window; NaN when the probe sees no contact."""
    if len(t) < 2:
        return math.nan
    mask = series.impact_window(t, p, rho0, c0, v, depth)
    return float(np.max(p[mask])) if mask.any() else math.nan


def measure(case: str, t: np.ndarray, probes: dict[str, np.ndarray], s) -> tuple[dict, dict]:
    """The case's MEASURES from its probe series: ({measure: value (Pa)}, {measure: why it is
    NaN}) for the Scene `s` that made them."""
    rho0, c0, v = s.fluid.rho0, s.c0, s.plate.velocity
    theory = series.acoustic_theory(rho0, c0, v)
    values, problems = {}, {}

    def take(name, compute):
        try:
            values[name] = float(compute())
        except ValueError as exc:
            values[name], problems[name] = math.nan, str(exc)

    if case == "piston":
        heights = {pr.name: float(pr.position[-1]) for pr in s.probes}
        take("plateau", lambda: piston_value(t, probes[PISTON_PROBE], s.time.end))
        for name in PISTON_FRONT_PROBES:
            take(f"front {name}", lambda name=name: front_peak(t, probes[name], theory, c0, heights[name]))
    else:
        p = probes[PLATE_PROBE]
        take("acoustic mean", lambda: series.acoustic_check(t, p, rho0, c0, v, s.plate.width / 2).mean)
        take(PEAK, lambda: plate_value(t, p, rho0, c0, v, s.tank.water_depth))
    return values, problems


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


# --------------------------------------------------------------------------- running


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
        if self.case == "piston":
            height = piston_height(self)
            if height is not None:
                out.append(f"tank.height={height!r}")
        return out


def overrides_for(spec: CaseSpec, extra: list[str] = ()) -> list[str]:
    """The spec's overrides, then `extra` (the --set options), as its run applies them."""
    return [*spec.overrides(), *extra]


def piston_height(spec: CaseSpec) -> float | None:
    """A taller tank where the piston scene's (1.1 m) leaves no kernel support above the
    plate at this dx (dx = 0.04 needs 1.14 m); None where the scene's is enough. Gravity is
    off in the piston scene and the plate spans the tank, so the air above is inert."""
    from taichi_sph.config.tomlcompat import tomllib

    raw = tomllib.loads(spec.scene_path().read_text())
    h_over_dx = spec.h_over_dx if spec.h_over_dx is not None else raw.get("resolution", {}).get("h_over_dx", 1.3)
    plate = raw.get("plate", {})
    top = raw["tank"]["water_depth"] + plate.get("gap", 0.0) + plate.get("thickness", 0.0)
    need = top + 2 * h_over_dx * spec.dx + spec.dx
    return math.ceil(need * 100) / 100 if need >= raw["tank"]["height"] else None


def _probes_needed(case: str) -> tuple[str, ...]:
    return (PISTON_PROBE, *PISTON_FRONT_PROBES) if case == "piston" else (PLATE_PROBE,)


def _run_row(spec: CaseSpec, s, plate_reference: float | None, **numbers) -> dict:
    """A run's row: the spec's and scene's numbers, the theory and (plate) the experiment, and `numbers`."""
    experiment = math.nan
    if spec.case == "plate":
        experiment = plate_reference if plate_reference is not None else plate_reference_pa()[0]
    return dict(case=spec.case, preset=s.numerics.preset, dx=s.resolution.dx, h_over_dx=s.resolution.h_over_dx,
                c0=s.c0, theory=series.acoustic_theory(s.fluid.rho0, s.c0, s.plate.velocity), experiment=experiment,
                **numbers)


def run_case(spec: CaseSpec, extra: list[str] = (), plate_reference: float | None = None) -> dict:
    """Run one case on the current backend (call backend.init first); return its row (see measure_rows)."""
    import taichi as ti

    from taichi_sph.sph.solver import BlowUp, Simulation

    s = spec.load_scene(extra)
    names = [pr.name for pr in s.probes]
    missing = [n for n in _probes_needed(spec.case) if n not in names]
    if missing:
        raise UsageError(f"case {spec.case}: the scene has no probe {', '.join(map(repr, missing))} "
                         f"(probes: {', '.join(names)})")
    end = s.time.end
    sim = Simulation(s)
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
    """Run every spec, each in its own process on `scheduler` (cluster.session), `jobs` at a
    time (default 1; on slurm / pbs a worker per case); the run rows (run_case) in spec order.
    A row kept in out_dir/cases from an earlier run with the same inputs is taken as it is
    (unless redo). on_row(row, kept) is called as each row is made (kept False) or found
    (kept True). measure_rows turns the run rows into the study's table."""
    extra = list(extra)
    reference = plate_reference_pa()[0] if any(sp.case == "plate" for sp in specs) else None
    folder = Path(out_dir) / CASES_DIR
    folder.mkdir(parents=True, exist_ok=True)
    rows: list[dict | None] = [None] * len(specs)
    todo = []
    for k, spec in enumerate(specs):
        inputs = dict(spec=asdict(spec), extra=extra, arch=arch, fp=int(fp), keep_awake=keep_awake,
                      plate_reference=reference)
        job = cluster.call_job(spec.stem, "taichi_sph.studies.study:case_row", inputs, folder, cpu=arch == "cpu")
        stored = None if redo else cluster.stored_result(Path(job.final), inputs)
        if stored is not None:
            rows[k] = stored
            if on_row is not None:
                on_row(stored, True)
        else:
            todo.append((k, job, inputs))
    if todo:
        progress = cluster.Progress("study", len(todo))

        def ended(i: int, result: cluster.JobResult) -> None:
            k, job, inputs = todo[i]
            row = cluster.stored_result(Path(job.final), inputs) if result.ok else None
            rows[k] = row if row is not None else _failed_row(specs[k], extra, reference,
                                                               result.message or "no row written")
            if on_row is not None:
                on_row(rows[k], False)

        with cluster.session(scheduler, cluster.workers_for(scheduler, jobs, len(todo), 1), cluster_config) as run:
            cluster.announce(progress, run, len(todo))
            cluster.run_jobs(run.client, [job for _, job, _ in todo], progress,
                             one_case_per_worker=run.one_case_per_worker, on_result=ended)
    return rows


# --------------------------------------------------------------------------- output


def _fmt(value) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def write_csv(rows: list[dict], path: Path) -> None:
    """The measure rows (measure_rows), COLUMNS in order, pressures in Pa."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([_fmt(r.get(c, "")) for c in COLUMNS])


def _pressure(x: float, case: str) -> str:
    if not math.isfinite(x):
        return "n/a"
    return f"{x / PA_PER_BAR:.4g} bar" if case == "plate" else f"{x:.4g} Pa"


def _pct(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:+.2f} %"


def _reference_is(r: dict) -> str:
    if r["reference_is"] == "Richardson":
        return f"Richardson, p = {r['order']:.3g}"
    return r["reference_is"]


def markdown(rows: list[dict], notes: list[str] = ()) -> str:
    """The study as Markdown: the measure rows; the Richardson extrapolations; per measure,
    how many of one preset's points the other dominates."""
    head = ["case", "preset", "measure", "dx (m)", "h/dx", "c0 (m/s)", "particles", "steps", "wall (s)", "value",
            "reference", "discretisation error", "model error (vs experiment)", "spread", "status"]
    cells = [[r["case"], r["preset"], r["measure"], f"{r['dx']:g}", f"{r['h_over_dx']:g}", f"{r['c0']:g}",
              str(r["particles"]), str(r["steps"]), f"{r['wall_s']:.3f}", _pressure(r["value"], r["case"]),
              f"{_pressure(r['reference'], r['case'])} ({_reference_is(r)})", _pct(r["error"]),
              _pct(r["model_error"]), _pct(r["spread"]), r.get("status", "ok")] for r in rows]
    lines = ["# Error against cost", ""] + ([*notes, ""] if notes else []) + markdown_table(head, cells)
    fits = extrapolations(rows)
    if fits:
        lines += ["", "## Richardson extrapolation", "",
                  "From the three finest resolutions: p = log(|f3 - f2| / |f2 - f1|) / log(r), f1 the finest, "
                  "f* = f1 + (f1 - f2) / (r^p - 1); where the order is undefined the reference is the finest "
                  "value. The model's error is f* against the experiment.", ""]
        head = ["case", "preset", "measure", "h/dx", "c0 (m/s)", "values, coarse to fine", "r", "order p",
                "extrapolated", "model error (f* vs experiment)", "note"]
        lines += markdown_table(head, [
            [f["case"], f["preset"], f["measure"], f"{f['h_over_dx']:g}", f"{f['c0']:g}",
             " -> ".join(f"{_pressure(v, f['case'])} (dx {dx:g})" for v, dx in zip(f["values"], f["dxs"])),
             f"{f['fit'].ratio:.3g}" if math.isfinite(f["fit"].ratio) else "n/a",
             f"{f['fit'].order:.3g}" if f["fit"].defined else "undefined",
             _pressure(f["fit"].value, f["case"]), _pct(f["model_error"]),
             f["fit"].note or "-"] for f in fits])
    pairs = dominance(rows)
    if pairs:
        lines += ["", "## Which preset dominates", "",
                  "A point dominates another when its wall time and its |discretisation error| are both at most "
                  "the other's.", ""]
        head = ["case", "measure", "h/dx", "c0 (m/s)", "seed points accurate dominates",
                "accurate points seed dominates"]
        lines += markdown_table(head, [[d["case"], d["measure"], f"{d['h_over_dx']:g}", f"{d['c0']:g}",
                                        f"{d['dominated']} of {d['of']}", f"{d['back']} of {d['of_back']}"]
                                       for d in pairs])
    return "\n".join(lines) + "\n"


# The plot's panels: (case, measure, which error), the model's error beside the P2 peak's.
PANELS = [("piston", "plateau", "error"), ("piston", "front z075", "error"), ("piston", "front z040", "error"),
          ("plate", "acoustic mean", "error"), ("plate", PEAK, "error"), ("plate", PEAK, "model_error")]
PRESET_COLOURS = {"seed": "tab:blue", "accurate": "tab:orange"}


def _panel_title(case: str, m: str, which: str) -> str:
    if which == "model_error":
        return f"{case}: {m} against the experiment (model)"
    return f"{case}: {m} against " + ("its Richardson value" if (case, m) in EXTRAPOLATED else "theory")


def plot(rows: list[dict], path: Path) -> None:
    """|error| against wall time, log-log: a panel per PANELS entry whose case ran, a curve per
    (preset, h/dx, c0), its colour the preset's, drawn coarse to fine (on a shared machine the
    wall times need not grow with it). Points with no finite non-zero error (the finest where
    it is its own reference) are left out."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    ran = {r["case"] for r in rows}
    panels = [p for p in PANELS if p[0] in ran] or PANELS[:1]
    columns = min(3, len(panels))
    lines = -(-len(panels) // columns)
    fig, axes = plt.subplots(lines, columns, figsize=(4.6 * columns, 3.9 * lines), squeeze=False)
    for ax, (case, m, which) in zip(axes.flat, panels):
        mine = [r for r in rows if r["case"] == case and r["measure"] == m]
        variants = sorted({(float(r["h_over_dx"]), float(r["c0"])) for r in mine})
        curves: dict[tuple, list[tuple[float, float, float]]] = {}
        for r in mine:
            e = r[which]
            if math.isfinite(e) and e != 0 and r["wall_s"] > 0:
                curves.setdefault(_curve(r), []).append((r["wall_s"], abs(e), r["dx"]))
        for (_, preset, _, h, c0), pts in curves.items():
            pts.sort(key=lambda pt: -pt[2])
            k = variants.index((h, c0))
            label = preset if len(variants) == 1 else f"{preset} (h/dx {h:g}, c0 {c0:g})"
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="os^vD"[k % 5], linestyle=("-", "--", ":")[k % 3],
                    color=PRESET_COLOURS.get(preset), label=label)
            for w, e, dx in pts:
                ax.annotate(f"{dx:g}", (w, e), textcoords="offset points", xytext=(4, 3), fontsize=7)
        if curves:
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.legend(fontsize=8)
            for axis, span in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
                if span[1] > 10 * span[0]:  # a decade's tick is in view: minor labels would crowd it
                    axis.set_minor_formatter(NullFormatter())
        else:
            ax.text(0.5, 0.5, "no finite errors to plot", ha="center", va="center", transform=ax.transAxes)
        ax.set_title(_panel_title(case, m, which), fontsize=9)
        ax.set_xlabel("wall time without compilation (s)", fontsize=8)
        ax.set_ylabel("|relative error|", fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    fig.suptitle("taichi-sph study: error against cost (points labelled by dx in m)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(rows: list[dict], out_dir: Path, notes: list[str] = ()) -> dict[str, Path]:
    """study.csv, study.md and study.png in out_dir from the measure rows."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = dict(csv=out_dir / "study.csv", md=out_dir / "study.md", png=out_dir / "study.png")
    write_csv(rows, paths["csv"])
    paths["md"].write_text(markdown(rows, notes))
    plot(rows, paths["png"])
    return paths


# --------------------------------------------------------------------------- command line


def _number_list(option: str, text: str, positive: bool = True) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UsageError(f"{option} {text}: expected numbers separated by commas, e.g. 0.04,0.02") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise UsageError(f"{option} {text}: expected numbers separated by commas, e.g. 0.04,0.02")
    if positive and any(v <= 0 for v in values):
        raise UsageError(f"{option} {text}: expected positive values")
    return values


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
    dxs = sorted(set(_number_list("--dx", args.dx)), reverse=True)
    names = _names("--cases", args.cases, CASES)
    presets = _names("--presets", getattr(args, "presets", ",".join(PRESETS)), tuple(PRESETS))
    chosen = [s for s in args.set if s.split("=", 1)[0].strip() == "numerics.preset"]
    if chosen:
        raise UsageError(f"--set {chosen[0]}: the study runs each preset of --presets (default "
                         f"{','.join(PRESETS)}); choose them there")
    hs = _number_list("--h-over-dx", args.h_over_dx) if args.h_over_dx else [None]
    c0s = _number_list("--c0", args.c0) if args.c0 else [None]
    end = getattr(args, "end", None)
    if end is not None and not (math.isfinite(end) and end > 0):
        raise UsageError(f"--end {end}: expected a positive time in seconds")
    return [CaseSpec(case, dx, h, c0, end, preset)
            for case in names for h in hs for c0 in c0s for dx in dxs for preset in presets]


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
    q.add_argument("--end", type=float, default=None,
                   help="end time (s) for every case (default: piston the scene's, plate 0.002)")
    q.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key in every run (repeatable; it wins over the preset's keys)")
    q.add_argument("--arch", default="cpu", help="cpu | cuda | vulkan | metal | gpu (default cpu)")
    q.add_argument("--fp", default="32", help="float precision: 32 or 64 (default 32)")
    q.add_argument("--redo", action="store_true", help="rerun cases whose row is already in OUT_DIR/cases")
    cluster.add_options(q, "1, so that no two timed cases share the cores")
    awake.add_option(q)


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
    backend.parse_fp(args.fp)
    backend.check_arch(args.arch)
    awake.check_mode(args.keep_awake)
    cluster.check_options(args)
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
