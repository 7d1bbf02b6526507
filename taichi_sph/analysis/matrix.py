"""A set of plate-impact runs beside the seed's tables: what each run measured, the accuracy
goals each case is judged by, and the report of them (Markdown and CSV) that `taichi-sph
matrix-report` writes (studies/matrix_report.py reads the files; analysis/matrix_figures.py
draws the figures).

The seed paper (Sdiq, Graham & Hughes) reports its 2D flat-plate matrix (V = 4, 5, 7 m/s;
aeration 0, 0.78, 1.02, 1.6 %) as peak pressures at P1-P3 next to the FROTH experiment
(Tables 1-4) and pressure impulses for pure water (Table 5). The report sets what a set of
runs measured in the same layout, so the two can be read side by side, and adds what the
seed does not show: the acoustic check on P2 (the pressure over the acoustic phase against
rho0 c0 V (1 + 2V/c0), docs/physics.md §12.3), the accuracy goals and the cost of each run.

Cases are identified from what each file records (scene values plate.velocity,
fluid.aeration and the derived c0 attribute), never from file names, so renamed or
hand-made runs are reported correctly. Reference values come from the seed's tables
(analysis/reference_tables.py); a case with no published value holds None, shown as '-'
(Markdown) or an empty cell (CSV).

    report = build_report([read_run("runs/plate2d_V4_a0.h5"), ...])
    report.goals()  # every case's accuracy goals, met or missed by how much
    markdown = write_report(report, "runs/report")  # report.md, peaks.csv, ..., goals.csv
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from taichi_sph.analysis import series
from taichi_sph.analysis.reference_tables import ReferenceTables, load_reference, same_aeration, same_velocity
from taichi_sph.analysis.tables import markdown_table
from taichi_sph.units import PA_PER_BAR, PERCENT

# A run file is what io.hdf5.read_run gives (RunFile: attrs, scene_values, time, probes, frames);
# the caller reads the files, so nothing here imports the I/O floor above it.
RunFile = Any

# The pulse bounds of an impulse sit where p falls to this fraction of the peak (report's default).
DEFAULT_THRESHOLD = 0.1
# The acoustic check reads P2, the plate centre (scenes/plate2d.toml).
ACOUSTIC_PROBE = "P2"

# The accuracy goals of the seed-matrix reproduction (docs/reproduction.md, Running it).
# The acoustic-phase mean is to be within these fractions of theory:
MEAN_TOLERANCE_PURE = 0.05
MEAN_TOLERANCE_AERATED = 0.10
# The overshoot (P2 peak in the acoustic phase over its mean) at most this, in every case:
OVERSHOOT_LIMIT = 1.2
# Pure water: the P2 peak within this fraction of the experiment, and the edge probes closer
# to the experiment than the seed's SPH.
PEAK_TOLERANCE = 0.10
EDGE_PROBES = ("P1", "P3")

# The side-by-side columns' order: the seed's scheme, the accurate preset, the air as particles.
MODEL_ORDER = ("seed", "accurate", "air")


# --------------------------------------------------------------------------- the report model


def _ratio(value: float | None, reference: float | None) -> float | None:
    if value is None or reference is None or reference == 0 or not math.isfinite(value):
        return None
    return value / reference


@dataclass(frozen=True)
class ProbePeak:
    """Peak gauge pressure of one probe beside the seed's tables (None: not available)."""

    probe: str
    sim_pa: float | None
    time: float | None  # s, when the peak occurs
    experiment_bar: float | None
    seed_sph_bar: float | None

    @property
    def sim_bar(self) -> float | None:
        return None if self.sim_pa is None else self.sim_pa / PA_PER_BAR

    @property
    def ratio_experiment(self) -> float | None:
        return _ratio(self.sim_bar, self.experiment_bar)

    @property
    def ratio_seed(self) -> float | None:
        return _ratio(self.sim_bar, self.seed_sph_bar)


@dataclass(frozen=True)
class ProbeImpulse:
    """Pressure impulse of one probe's main pulse: the seed's 1/2 P_max (dt_rise + dt_fall)
    and the plain integral (Pa s), beside seed Table 5 (pure water only)."""

    probe: str
    seed_pa_s: float | None
    integral_pa_s: float | None
    experiment_pa_s: float | None
    seed_sph_pa_s: float | None
    closed: bool = True  # False: the pulse had not fallen back by the end of the series

    @property
    def ratio_experiment(self) -> float | None:
        return _ratio(self.seed_pa_s, self.experiment_pa_s)

    @property
    def ratio_seed(self) -> float | None:
        return _ratio(self.seed_pa_s, self.seed_sph_pa_s)


@dataclass
class CaseReport:
    """Everything reported about one run file."""

    run: RunFile
    velocity: float  # m/s
    aeration: float  # air volume fraction
    c0: float  # m/s, the sound speed the run used
    seed_c0: float | None  # m/s, the seed's c0 for this aeration level
    rho0: float
    dx: float | None
    status: str
    wall_time: float | None  # s, the run loop (compilation excluded)
    n_fluid: int | None
    steps: int | None
    peaks: list[ProbePeak] = field(default_factory=list)
    impulses: list[ProbeImpulse] = field(default_factory=list)
    acoustic: series.AcousticCheck | None = None
    acoustic_note: str = ""
    model: str = "seed"  # model_label: the numerics preset, or "air" where the air is particles

    @property
    def path(self) -> Path:
        return self.run.path

    @property
    def complete(self) -> bool:
        return self.status == "complete"

    def peak(self, probe: str) -> ProbePeak | None:
        return next((p for p in self.peaks if p.probe == probe), None)


@dataclass
class Report:
    """A set of cases (sorted by aeration, c0, velocity) and where the references came from."""

    cases: list[CaseReport]
    reference: ReferenceTables
    threshold_fraction: float = DEFAULT_THRESHOLD

    def groups(self) -> list[tuple[float, float, list[CaseReport]]]:
        """Cases grouped by (aeration, c0): one peak table each, as seed Tables 1-4."""
        out: list[tuple[float, float, list[CaseReport]]] = []
        for case in self.cases:
            if out and same_aeration(out[-1][0], case.aeration) and math.isclose(out[-1][1], case.c0):
                out[-1][2].append(case)
            else:
                out.append((case.aeration, case.c0, [case]))
        return out

    def velocities(self) -> list[float]:
        return sorted({c.velocity for c in self.cases})

    def models(self) -> list[str]:
        """The models in the set (model_label), in MODEL_ORDER, any other after them."""
        found = {c.model for c in self.cases}
        return [m for m in MODEL_ORDER if m in found] + sorted(found - set(MODEL_ORDER))

    def goals(self) -> list[GoalCheck]:
        """Every case's accuracy goals (goal_checks), in the order of the cases."""
        return [g for c in self.cases for g in goal_checks(c)]


@dataclass(frozen=True)
class GoalCheck:
    """One accuracy goal for one case: what was measured, the goal, and by how much the case
    falls outside it (`miss`, 0 when met; None when the case cannot be judged)."""

    case: CaseReport
    goal: str  # what is measured
    target: str  # the goal, in words
    value: float | None
    miss: float | None

    @property
    def met(self) -> bool | None:
        return None if self.miss is None else self.miss <= 0.0


def _within(case: CaseReport, goal: str, value: float | None, tolerance: float, target: str) -> GoalCheck:
    """|value - 1| <= tolerance; missed by how far |value - 1| exceeds it."""
    miss = None if value is None else max(abs(value - 1.0) - tolerance, 0.0)
    return GoalCheck(case, goal, target, value, miss)


def goal_checks(case: CaseReport) -> list[GoalCheck]:
    """The reproduction's goals for one case: the acoustic-phase mean within 5 % of theory (pure
    water) or 10 % (aerated); the overshoot at most 1.2; and for pure water the P2 peak within
    10 % of the experiment and each edge probe's peak closer to the experiment than the
    seed's (both as relative errors)."""
    a = case.acoustic
    pure = same_aeration(case.aeration, 0.0)
    tolerance = MEAN_TOLERANCE_PURE if pure else MEAN_TOLERANCE_AERATED
    checks = [
        _within(case, "acoustic mean / theory", None if a is None else a.ratio, tolerance,
                f"within {tolerance * PERCENT:g} % of 1"),
        GoalCheck(case, "overshoot", f"at most {OVERSHOOT_LIMIT:g}", None if a is None else a.overshoot,
                  None if a is None else max(a.overshoot - OVERSHOOT_LIMIT, 0.0)),
    ]
    if not pure:
        return checks
    p2 = case.peak(ACOUSTIC_PROBE)
    checks.append(_within(case, f"{ACOUSTIC_PROBE} peak / experiment", p2.ratio_experiment if p2 else None,
                          PEAK_TOLERANCE, f"within {PEAK_TOLERANCE * PERCENT:g} % of 1"))
    for name in EDGE_PROBES:
        peak = case.peak(name)
        if peak is None:
            continue
        ours = None if peak.ratio_experiment is None else abs(peak.ratio_experiment - 1.0)
        seed = _ratio(peak.seed_sph_bar, peak.experiment_bar)
        seed_error = None if seed is None else abs(seed - 1.0)
        target = ("closer to the experiment than the seed" if seed_error is None
                  else f"below the seed's {seed_error:.3f}")
        miss = None if ours is None or seed_error is None else max(ours - seed_error, 0.0)
        checks.append(GoalCheck(case, f"{name} peak: relative error against the experiment", target, ours, miss))
    return checks


# --------------------------------------------------------------------------- building it


def _number(value, what: str, path: Path) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{path}: {what} = {value!r} is not a number") from None
    return out


def _optional_attr(attrs: dict, key: str, kind=float):
    value = attrs.get(key)
    return None if value is None else kind(value)


def _probe_peaks(run: RunFile, aeration: float, velocity: float,
                 reference: ReferenceTables) -> list[ProbePeak]:
    rows = []
    for name, p in run.probes.items():
        ref = reference.peak(aeration, velocity, name)
        sim_pa = time = None
        window = _impact(run, name)
        if window.any():
            i = int(np.flatnonzero(window)[np.argmax(p[window])])
            sim_pa, time = float(p[i]), float(run.time[i])
        rows.append(ProbePeak(probe=name, sim_pa=sim_pa, time=time,
                              experiment_bar=ref.experiment_bar if ref else None,
                              seed_sph_bar=ref.seed_sph_bar if ref else None))
    return rows


def _probe_impulses(run: RunFile, aeration: float, velocity: float, reference: ReferenceTables,
                    threshold_fraction: float) -> list[ProbeImpulse]:
    rows = []
    for name, p in run.probes.items():
        # Table 5 is pure water only.
        ref = reference.impulse(velocity, name) if same_aeration(aeration, 0.0) else None
        seed = integral = None
        closed = True
        window = _impact(run, name)
        if window.sum() >= 2 and np.max(p[window]) > 0:
            t = run.time[window]
            imp = series.pressure_impulse(t, p[window], threshold_fraction=threshold_fraction)
            seed, integral = imp.seed, imp.integral
            closed = imp.t_end < t[-1]
        rows.append(ProbeImpulse(probe=name, seed_pa_s=seed, integral_pa_s=integral,
                                 experiment_pa_s=ref.experiment_pa_s if ref else None,
                                 seed_sph_pa_s=ref.seed_sph_pa_s if ref else None, closed=closed))
    return rows


def _impact(run: RunFile, probe: str) -> np.ndarray:
    """The impact part of a probe's series (series.impact_window): from contact until the
    floor's echo returns. The seed's tables report the impact, not later tank events."""
    sv = run.scene_values
    return series.impact_window(run.time, run.probes[probe], float(sv.get("fluid.rho0", 1000.0)),
                                  float(run.attrs["c0"]), float(sv["plate.velocity"]),
                                  float(sv["tank.water_depth"]))


def _acoustic(run: RunFile, rho0: float, c0: float, velocity: float,
              half_width: float) -> tuple[series.AcousticCheck | None, str]:
    """The acoustic check on P2, or None and the reason it cannot be made."""
    p = run.probes.get(ACOUSTIC_PROBE)
    if p is None:
        return None, f"no probe {ACOUSTIC_PROBE}"
    try:
        return series.acoustic_check(run.time, p, rho0, c0, velocity, half_width), ""
    except ValueError as exc:
        return None, str(exc)


def model_label(scene_values: dict) -> str:
    """What a run modelled, for the side-by-side columns: "air" when the air is particles of its
    own (`[air] model = "particles"`), else the numerics preset ("seed", "accurate", "custom")."""
    if scene_values.get("air.model", "none") == "particles":
        return "air"
    return str(scene_values.get("numerics.preset", "seed"))


def case_report(run: RunFile, reference: ReferenceTables,
                threshold_fraction: float = DEFAULT_THRESHOLD) -> CaseReport:
    """Report one run file, its case taken from the scene values it records."""
    sv, attrs = run.scene_values, run.attrs
    velocity = _number(sv.get("plate.velocity"), "plate.velocity", run.path)
    aeration = _number(sv.get("fluid.aeration", 0.0), "fluid.aeration", run.path)
    # The derived attribute is numeric even when the scene says c0 = "brennen".
    c0 = _number(attrs.get("c0", sv.get("fluid.c0")), "c0", run.path)
    rho0 = _number(sv.get("fluid.rho0"), "fluid.rho0", run.path)
    half_width = _number(sv.get("plate.width"), "plate.width", run.path) / 2
    case = CaseReport(
        run=run, velocity=velocity, aeration=aeration, c0=c0,
        seed_c0=reference.seed_sound_speed(aeration), rho0=rho0,
        dx=_optional_attr(sv, "resolution.dx"), status=str(attrs.get("status", "unknown")),
        wall_time=_optional_attr(attrs, "wall_time"), n_fluid=_optional_attr(attrs, "n_fluid", int),
        steps=_optional_attr(attrs, "steps", int),
        peaks=_probe_peaks(run, aeration, velocity, reference),
        impulses=_probe_impulses(run, aeration, velocity, reference, threshold_fraction),
        model=model_label(sv))
    case.acoustic, case.acoustic_note = _acoustic(run, rho0, c0, velocity, half_width)
    return case

def build_report(runs: Iterable[RunFile], reference: ReferenceTables | None = None,
                 threshold_fraction: float = DEFAULT_THRESHOLD) -> Report:
    """Report every run file (as io.hdf5.read_run gives it) against the seed's tables."""
    reference = reference or load_reference()
    cases = [case_report(r, reference, threshold_fraction) for r in runs]
    cases.sort(key=lambda c: (c.aeration, c.c0, c.velocity, str(c.path)))
    return Report(cases=cases, reference=reference, threshold_fraction=threshold_fraction)


# --------------------------------------------------------------------------- Markdown

MISSING = "-"





def _fmt(value: float | None, spec: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return MISSING
    return format(value, spec)


def _pct(aeration: float) -> str:
    return format(round(aeration * PERCENT, 6), "g")


def _same_case(a: CaseReport, b: CaseReport) -> bool:
    return (same_velocity(a.velocity, b.velocity) and same_aeration(a.aeration, b.aeration)
            and math.isclose(a.c0, b.c0) and a.model == b.model)


def _case_cell(case: CaseReport, report: Report) -> str:
    """The velocity, with the model where the set holds more than one, the file name where
    another run has the same case and model, and the status where the run did not complete."""
    text = format(case.velocity, "g")
    if len(report.models()) > 1:
        text += f" ({case.model})"
    if sum(_same_case(case, other) for other in report.cases) > 1:
        text += f" [{case.path.name}]"
    return text if case.complete else f"{text} ({case.status.split(':')[0]})"


def p2_side_by_side(peaks: dict[tuple[float, float, str], float], models: list[str],
                    reference: ReferenceTables) -> list[str]:
    """The P2 peak of each model beside the experiment and the seed paper's SPH, one row per
    (aeration, V) in the seed's matrix order, as a Markdown table. `peaks` maps (aeration,
    velocity, model) to P2 in bar; a case a model lacks shows '-'. matrix-report builds it from
    run files, `taichi-sph validate --docs` from validate's rows (the README's table)."""
    cases: list[tuple[float, float]] = []
    for a, v, _ in sorted(peaks):
        if not any(same_aeration(a, b) and same_velocity(v, w) for b, w in cases):
            cases.append((a, v))

    def value(aeration: float, velocity: float, model: str) -> float | None:
        return next((bar for (a, v, m), bar in peaks.items()
                     if m == model and same_aeration(a, aeration) and same_velocity(v, velocity)), None)

    rows, all_ratios = [], []
    for aeration, velocity in cases:
        ref = reference.peak(aeration, velocity, ACOUSTIC_PROBE)
        experiment = None if ref is None else ref.experiment_bar
        seed_c0 = reference.seed_sound_speed(aeration)
        sims = [value(aeration, velocity, m) for m in models]
        ratios = [None if s is None or not experiment else s / experiment for s in sims]
        all_ratios.append(ratios)
        rows.append((f"{_pct(aeration)} %" if aeration else "0", _fmt(seed_c0, "g"), format(velocity, "g"),
                     *(_fmt(s, ".2f") for s in sims), _fmt(experiment, "g"),
                     _fmt(None if ref is None else ref.seed_sph_bar, "g"), *(_fmt(r, ".2f") for r in ratios)))
    header = ("aeration", "seed's c0 (m/s)", "V (m/s)", *(f"P2, {m} (bar)" for m in models), "experiment (bar)",
              "seed paper's SPH (bar)", *(f"{m} / exp." for m in models))
    logs = {m: [abs(math.log(r)) for r in column if r is not None]
            for m, column in zip(models, zip(*all_ratios, strict=True), strict=True)} if all_ratios else {}
    summary = "; ".join(f"{m} {sum(v) / len(v):.2f} ({len(v)} cases)" for m, v in logs.items() if v)
    return markdown_table(header, rows) + (["", f"Mean \\|ln(P2 / experiment)\\|: {summary}."] if summary else [])


def _side_by_side_section(report: Report) -> list[str]:
    """The side-by-side P2 table over the set's models. A seed or accurate run at another c0 than
    the seed's for its aeration is left out (it is in the tables below); where one model has
    several runs of a case, the first (in the Runs order) is shown and the others are named."""
    models = report.models()
    peaks: dict[tuple[float, float, str], float] = {}
    shown: dict[tuple[float, float, str], CaseReport] = {}
    notes, off_c0 = [], 0
    for c in report.cases:
        p = c.peak(ACOUSTIC_PROBE)
        if p is None or p.sim_bar is None:
            continue
        if c.model != "air" and (c.seed_c0 is None or not math.isclose(c.c0, c.seed_c0)):
            off_c0 += 1
            continue
        key = next((k for k in shown if same_aeration(k[0], c.aeration) and same_velocity(k[1], c.velocity)
                    and k[2] == c.model), (c.aeration, c.velocity, c.model))
        if key in shown:
            notes.append(f"- V = {c.velocity:g}, aeration {_pct(c.aeration)} %, {c.model}: {shown[key].path.name} "
                         f"shown; {c.path.name} also in the set")
            continue
        shown[key], peaks[key] = c, p.sim_bar
    lines = ["## P2 by model", "",
             f"The {ACOUSTIC_PROBE} peak of each model in the set ({', '.join(models)}: the numerics preset, "
             "or air where the air is particles of its own) beside the FROTH experiment and the seed paper's "
             "SPH. The seed and accurate runs use the seed's fitted c0; the air model's water has its own "
             "(1480 m/s) and its aeration is a bubbly mixture.", ""]
    if not peaks:
        return lines + ["No run with a P2 peak at the seed's c0 or with the air.", ""]
    lines += p2_side_by_side(peaks, [m for m in models if any(k[2] == m for k in peaks)], report.reference)
    if off_c0:
        notes.append(f"- {off_c0} run(s) of the seed's or the accurate scheme at another c0 than the seed's: "
                     "in the tables below, not here")
    return lines + ([""] + notes if notes else []) + [""]


def _runs_section(report: Report) -> list[str]:
    rows = [(c.path.name, format(c.velocity, "g"), _pct(c.aeration), format(c.c0, "g"),
             _fmt(c.dx, "g"), c.status, _fmt(c.n_fluid, "d"), _fmt(c.steps, "d"), _fmt(c.wall_time, ".1f"))
            for c in report.cases]
    return ["## Runs", "",
            *markdown_table(("file", "V (m/s)", "aeration (%)", "c0 (m/s)", "dx (m)", "status", "fluid particles",
                     "steps", "wall time (s)"), rows),
            "", "Wall time is the run loop, kernel compilation excluded.", ""]


def _peak_group_heading(aeration: float, c0: float, seed_c0: float | None) -> str:
    text = f"### Aeration {_pct(aeration)} %, c0 = {c0:g} m/s"
    if seed_c0 is None:
        return text + " (no seed table for this aeration)"
    if not math.isclose(seed_c0, c0):
        return text + f" (the seed used c0 = {seed_c0:g} m/s)"
    return text


def _peaks_section(report: Report) -> list[str]:
    lines = ["## Peak gauge pressure (seed Tables 1-4)", "",
             "Largest pressure of the impact: from contact until the tank floor's echo can return "
             "(2 depth / c0; series.impact_window); experiment: FROTH (Ma et al. 2016).", ""]
    for aeration, c0, cases in report.groups():
        rows = [(_case_cell(c, report), p.probe, _fmt(p.sim_bar, ".3f"), _fmt(p.experiment_bar, "g"),
                 _fmt(p.ratio_experiment, ".2f"), _fmt(p.seed_sph_bar, "g"), _fmt(p.ratio_seed, ".2f"))
                for c in cases for p in c.peaks]
        lines += [_peak_group_heading(aeration, c0, cases[0].seed_c0), "",
                  *markdown_table(("V (m/s)", "probe", "SPH (bar)", "experiment (bar)", "SPH / exp.",
                           "seed SPH (bar)", "SPH / seed"), rows), ""]
    return lines


def _impulses_section(report: Report) -> list[str]:
    lines = ["## Pressure impulse, pure water (seed Table 5)", "",
             f"Main pulse bounded where p falls to {report.threshold_fraction:g} of its peak. "
             "'seed def.' is 1/2 P_max (dt_rise + dt_fall), as the seed defines it (the ratios use it); "
             "'integral' is the time integral of p over the same pulse.", ""]
    water = [c for c in report.cases if same_aeration(c.aeration, 0.0)]
    if not water:
        return lines + ["No pure-water run in this set.", ""]
    rows = [(_case_cell(c, report), i.probe + ("" if i.closed else " *"), _fmt(i.seed_pa_s, ".1f"),
             _fmt(i.integral_pa_s, ".1f"), _fmt(i.experiment_pa_s, "g"), _fmt(i.ratio_experiment, ".2f"),
             _fmt(i.seed_sph_pa_s, "g"), _fmt(i.ratio_seed, ".2f"))
            for c in water for i in c.impulses]
    lines += markdown_table(("V (m/s)", "probe", "seed def. (Pa s)", "integral (Pa s)", "experiment (Pa s)",
                     "seed def. / exp.", "seed SPH (Pa s)", "seed def. / seed"), rows)
    if not all(i.closed for c in water for i in c.impulses):
        lines += ["", "\\* the pulse had not fallen back by the end of the run: a lower bound."]
    return lines + [""]


def _acoustic_section(report: Report) -> list[str]:
    lines = ["## Acoustic phase at P2", "",
             "theory = rho0 c0 V (1 + 2V/c0); the window runs from contact (p first reaches 5 % of theory) "
             "for (plate width / 2) / c0; ratio = mean over the window / theory; "
             "overshoot = largest P2 sample in the window / mean.", ""]
    rows, notes = [], []
    for c in report.cases:
        a = c.acoustic
        window = MISSING if a is None else f"{a.t_contact * 1e3:.3f}-{a.t_relief * 1e3:.3f}"
        rows.append((_case_cell(c, report), _pct(c.aeration), format(c.c0, "g"),
                     _fmt(None if a is None else a.theory / PA_PER_BAR, ".3f"),
                     _fmt(None if a is None else a.mean / PA_PER_BAR, ".3f"),
                     _fmt(None if a is None else a.ratio, ".3f"),
                     _fmt(None if a is None else a.peak / PA_PER_BAR, ".3f"),
                     _fmt(None if a is None else a.overshoot, ".3f"), window))
        if a is None:
            notes.append(f"- {c.path.name}: no acoustic check: {c.acoustic_note}")
    lines += markdown_table(("V (m/s)", "aeration (%)", "c0 (m/s)", "theory (bar)", "mean (bar)", "ratio",
                     "window peak (bar)", "overshoot", "window (ms)"), rows)
    return lines + ([""] + notes if notes else []) + [""]


def _goal_result(g: GoalCheck) -> str:
    if g.met is None:
        return "cannot be judged"
    return "met" if g.met else f"**missed** by {g.miss:.3f}"


def _goals_section(report: Report) -> list[str]:
    goals = report.goals()
    judged = [g for g in goals if g.met is not None]
    met = sum(bool(g.met) for g in judged)
    lines = ["## Accuracy goals", "",
             "The goals of the reproduction (docs/reproduction.md, *Running it*): the acoustic-phase "
             f"mean within {MEAN_TOLERANCE_PURE * PERCENT:g} % of theory for pure water and "
             f"{MEAN_TOLERANCE_AERATED * PERCENT:g} % aerated, the overshoot at most {OVERSHOOT_LIMIT:g}, "
             f"and for pure water the {ACOUSTIC_PROBE} peak within {PEAK_TOLERANCE * PERCENT:g} % of the "
             f"experiment and {' and '.join(EDGE_PROBES)} closer to it than the seed. A miss is the distance "
             "outside the goal, in the value's units.", "",
             f"**{met} of {len(judged)} met**" + (f" ({len(goals) - len(judged)} cannot be judged)."
                                                  if len(judged) < len(goals) else "."), ""]
    kinds = list(dict.fromkeys(g.goal for g in goals))
    lines += [f"- {kind}: {sum(bool(g.met) for g in judged if g.goal == kind)} of "
              f"{sum(g.goal == kind for g in judged)} met" for kind in kinds] + [""]
    rows = [(_case_cell(g.case, report), _pct(g.case.aeration), g.goal, g.target, _fmt(g.value, ".3f"),
             _goal_result(g)) for g in goals]
    lines += markdown_table(("V (m/s)", "aeration (%)", "measured", "goal", "value", "result"), rows)
    return lines + [""]


def render_markdown(report: Report) -> str:
    """The report as Markdown: runs, peaks per aeration level, impulses, acoustic check, goals."""
    lines = ["# Flat-plate impact: simulation beside the seed paper", "",
             f"{len(report.cases)} run(s); reference tables from {report.reference.directory}.", ""]
    lines += _runs_section(report) + _side_by_side_section(report) + _peaks_section(report)
    lines += _impulses_section(report)
    lines += _acoustic_section(report) + _goals_section(report)
    return "\n".join(lines)


# --------------------------------------------------------------------------- CSV


def _csv_value(value):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return value


def _case_columns(c: CaseReport) -> dict:
    return dict(file=str(c.path), model=c.model, velocity_ms=c.velocity, aeration_pct=round(c.aeration * PERCENT, 6),
                c0_ms=c.c0, status=c.status)


def _peak_rows(report: Report) -> list[dict]:
    return [dict(_case_columns(c), probe=p.probe, sim_bar=p.sim_bar, peak_time_s=p.time,
                 experiment_bar=p.experiment_bar, ratio_experiment=p.ratio_experiment,
                 seed_sph_bar=p.seed_sph_bar, ratio_seed_sph=p.ratio_seed)
            for c in report.cases for p in c.peaks]


def _impulse_rows(report: Report) -> list[dict]:
    return [dict(_case_columns(c), probe=i.probe, impulse_seed_pa_s=i.seed_pa_s,
                 impulse_integral_pa_s=i.integral_pa_s, experiment_pa_s=i.experiment_pa_s,
                 ratio_experiment=i.ratio_experiment, seed_sph_pa_s=i.seed_sph_pa_s,
                 ratio_seed_sph=i.ratio_seed, pulse_closed=i.closed)
            for c in report.cases for i in c.impulses]


def _acoustic_rows(report: Report) -> list[dict]:
    rows = []
    for c in report.cases:
        a = c.acoustic
        values = dict(t_contact_s=None, t_relief_s=None, theory_pa=None, mean_pa=None, ratio=None,
                      window_peak_pa=None, overshoot=None)
        if a is not None:
            values = dict(t_contact_s=a.t_contact, t_relief_s=a.t_relief, theory_pa=a.theory, mean_pa=a.mean,
                          ratio=a.ratio, window_peak_pa=a.peak, overshoot=a.overshoot)
        rows.append(dict(_case_columns(c), probe=ACOUSTIC_PROBE, **values, note=c.acoustic_note))
    return rows


def _goal_rows(report: Report) -> list[dict]:
    return [dict(_case_columns(g.case), goal=g.goal, target=g.target, value=g.value,
                 met="" if g.met is None else g.met, miss=g.miss)
            for g in report.goals()]


def _run_rows(report: Report) -> list[dict]:
    return [dict(_case_columns(c), dx_m=c.dx, n_fluid=c.n_fluid, steps=c.steps, wall_time_s=c.wall_time)
            for c in report.cases]


def _write_csv(path: Path, rows: list[dict]) -> None:
    if not rows:
        path.write_text("")
        return
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows({k: _csv_value(v) for k, v in row.items()} for row in rows)


def write_report(report: Report, out_dir: str | Path) -> str:
    """Write report.md, peaks.csv, impulses.csv, acoustic.csv, runs.csv and goals.csv into out_dir
    (created if needed); return the Markdown text."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    text = render_markdown(report)
    (out_dir / "report.md").write_text(text + "\n")
    _write_csv(out_dir / "peaks.csv", _peak_rows(report))
    _write_csv(out_dir / "impulses.csv", _impulse_rows(report))
    _write_csv(out_dir / "acoustic.csv", _acoustic_rows(report))
    _write_csv(out_dir / "runs.csv", _run_rows(report))
    _write_csv(out_dir / "goals.csv", _goal_rows(report))
    return text
