"""What a set of plate-impact runs measured, case by case, beside the seed's tables, and the
accuracy goals each case is judged by: the data that `matrix_report` tabulates and `plots`
draws (both import it; it imports neither).

Cases are identified from what each file records (scene values plate.velocity,
fluid.aeration and the derived c0 attribute), never from file names, so renamed or
hand-made runs are reported correctly. Reference values come from the seed's tables
(studies.reference); a case with no published value holds None.

    report = build_report(["runs/plate2d_V4_a0.h5", ...])
    report.goals()  # every case's accuracy goals, met or missed by how much
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taichi_sph.analysis import series
from taichi_sph.io.hdf5 import RunFile, read_run
from taichi_sph.studies.reference import ReferenceTables, load_reference, same_aeration
from taichi_sph.units import PA_PER_BAR, PERCENT

__all__ = [
    "DEFAULT_THRESHOLD",
    "ACOUSTIC_PROBE",
    "ProbePeak",
    "ProbeImpulse",
    "CaseReport",
    "Report",
    "GoalCheck",
    "goal_checks",
    "case_report",
    "build_report",
]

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


def build_report(files: Iterable[str | Path | RunFile], reference: ReferenceTables | None = None,
                 threshold_fraction: float = DEFAULT_THRESHOLD) -> Report:
    """Read every run file (paths or RunFile) and report it against the seed's tables."""
    reference = reference or load_reference()
    runs = [f if isinstance(f, RunFile) else read_run(f) for f in files]
    cases = [case_report(r, reference, threshold_fraction) for r in runs]
    cases.sort(key=lambda c: (c.aeration, c.c0, c.velocity, str(c.path)))
    return Report(cases=cases, reference=reference, threshold_fraction=threshold_fraction)

