"""`taichi-sph matrix-report`: a set of plate-impact runs beside the seed paper and the experiment.

The seed paper (Sdiq, Graham & Hughes) reports its 2D flat-plate matrix (V = 4, 5, 7 m/s;
aeration 0, 0.78, 1.02, 1.6 %) as peak pressures at P1-P3 next to the FROTH experiment
(Tables 1-4) and pressure impulses for pure water (Table 5). This module writes what a set
of taichi-sph run files measured (studies.matrix_results) in the same layout, so the two can be
read side by side, and adds what the seed does not show: the acoustic check on P2 (the
pressure over the acoustic phase against rho0 c0 V (1 + 2V/c0), docs/physics.md §12.3), the
accuracy goals and the cost of each run. The figures are studies.plots.

Reference values come from the seed's tables (studies.reference: the copies shipped in
taichi_sph/studies/reference, or $TAICHI_SPH_REFERENCE_DIR); a case with no published value
shows '-' (Markdown) or an empty cell (CSV).

    report = build_report(["runs/plate2d_V4_a0.h5", ...])
    markdown = write_report(report, "runs/report")  # report.md, peaks.csv, ..., goals.csv
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

from taichi_sph.errors import ReferenceDataError, UsageError
from taichi_sph.studies.matrix_results import (
    ACOUSTIC_PROBE,
    DEFAULT_THRESHOLD,
    EDGE_PROBES,
    MEAN_TOLERANCE_AERATED,
    MEAN_TOLERANCE_PURE,
    OVERSHOOT_LIMIT,
    PEAK_TOLERANCE,
    CaseReport,
    GoalCheck,
    ProbeImpulse,
    ProbePeak,
    Report,
    build_report,
    case_report,
    goal_checks,
)
from taichi_sph.studies.reference import (
    REFERENCE_ENV,
    ImpulseReference,
    PeakReference,
    ReferenceTables,
    load_reference,
    reference_dir,
    same_aeration,
    same_velocity,
)
from taichi_sph.studies.tables import markdown_table
from taichi_sph.units import PA_PER_BAR, PERCENT

# This module's own names are the Markdown, the CSV and the command; the report's model
# (matrix_results) and the seed's tables (reference) are named here too, so that
# `matrix_report.build_report(...)` keeps working for the callers that use it.
__all__ = [
    "ReferenceDataError",
    "PeakReference",
    "ImpulseReference",
    "ReferenceTables",
    "ProbePeak",
    "ProbeImpulse",
    "CaseReport",
    "Report",
    "GoalCheck",
    "goal_checks",
    "reference_dir",
    "load_reference",
    "same_aeration",
    "case_report",
    "build_report",
    "p2_side_by_side",
    "render_markdown",
    "write_report",
    "add_parser",
    "cmd_matrix_report",
]

MISSING = "-"


# --------------------------------------------------------------------------- Markdown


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


# --------------------------------------------------------------------------- command line


def add_parser(subparsers) -> None:
    """Register `taichi-sph matrix-report FILES... --out DIR`."""
    q = subparsers.add_parser("matrix-report", help="tables (and plots) over a set of plate runs, "
                                                    "beside the seed paper and the experiment")
    q.add_argument("files", nargs="+", metavar="FILE.h5", help="run files (cases read from their scene values)")
    q.add_argument("--out", required=True, metavar="DIR",
                   help="directory for report.md, peaks.csv, impulses.csv, acoustic.csv, runs.csv, "
                        "goals.csv and plots")
    q.add_argument("--threshold", type=float, default=DEFAULT_THRESHOLD,
                   help=f"impulse pulse bounds at this fraction of the peak (default {DEFAULT_THRESHOLD:g})")
    q.add_argument("--reference", metavar="DIR",
                   help=f"directory of the seed's tables (default ${REFERENCE_ENV} or the tables shipped with the "
                        "package)")
    q.add_argument("--plots", action=argparse.BooleanOptionalAction, default=True,
                   help="write PNG plots (default on; --no-plots to skip)")


def cmd_matrix_report(args) -> int:
    """Build the report, write it to --out, print the Markdown (and the plot notes)."""
    if not 0 <= args.threshold < 1:
        raise UsageError(f"--threshold {args.threshold}: expected a fraction in [0, 1)")
    try:
        reference = load_reference(args.reference)
        report = build_report(args.files, reference=reference, threshold_fraction=args.threshold)
    except (ReferenceDataError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    text = write_report(report, args.out)
    print(text)
    if args.plots:
        from taichi_sph.studies.plots import write_plots  # matplotlib loads only when plots are asked for

        notes: list[str] = []
        paths = write_plots(report, args.out, notes=notes)
        print(f"plots: {len(paths)} written to {args.out}")
        for note in notes:
            print(f"  note: {note}")
    return 0
