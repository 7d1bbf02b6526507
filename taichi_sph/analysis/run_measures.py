"""Numbers measured from one run: its Scene and its run file (RunResult), over the existing
analysis (series, report, matrix, dambreak, splash). No case is run here: the study
(studies/study.py) and validate's rows (studies/validate_checks.py) run the cases and read their
numbers from these functions. Each raises ValueError when it cannot say.

- the study's measures of its two cases (MEASURES, measure): the piston's plateau and the
  peaks at its fixed probes as the front passes, the plate's acoustic mean and P2 peak;
- the validate rows' measures: ratios to theory or to the experiment, the dam break's front
  and wall peaks, the gas piston's peak, the 3D plate's symmetry and splash, and the like.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from taichi_sph.analysis import dambreak, matrix, series, splash
from taichi_sph.analysis import report as run_report
from taichi_sph.analysis.reference_tables import load_reference
from taichi_sph.config.scene_model import Scene

PLATE_PROBE = "P2"
PISTON_PROBE = "plate"
PISTON_FRONT_PROBES = ("z075", "z040")  # fixed probes 0.25 m and 0.6 m below the surface
PISTON_FROM = 0.25  # the plateau is averaged over [PISTON_FROM * end, end]
FRONT_ARRIVAL = 0.5  # the front has reached a fixed probe when it reads this fraction of theory
# Each case's measures; the P2 peak's reference is its Richardson extrapolation, every other's
# the acoustic theory. Only the P2 peak has an experiment to give the model's error against.
PEAK = "P2 peak"
MEASURES = {"piston": ("plateau", "front z075", "front z040"), "plate": ("acoustic mean", PEAK)}


@dataclass
class RunResult:
    """One run: the validated Scene that made it, its run file read back (io.hdf5.read_run), its
    wall time (s) and its status."""

    scene: Scene
    file: Any  # io.hdf5.RunFile, read by the caller (nothing here imports the I/O floor above)
    wall_s: float

    @property
    def status(self) -> str:
        return str(self.file.attrs.get("status"))

    def probe(self, name: str) -> np.ndarray:
        return self.file.probes[name]


# --------------------------------------------------------------------------- the study's cases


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


# --------------------------------------------------------------------------- validate's rows


def theory(run: RunResult) -> float:
    """rho0 c0 V (1 + 2V/c0) for the run's scene (series.acoustic_theory)."""
    s = run.scene
    return series.acoustic_theory(s.fluid.rho0, s.c0, s.plate.velocity)


def study_measure(case: str, name: str) -> Callable[[RunResult], float]:
    """The study's measure `name` (MEASURES[case]) over theory."""
    def over_theory(run: RunResult) -> float:
        values, problems = measure(case, run.file.time, run.file.probes, run.scene)
        if name in problems:
            raise ValueError(problems[name])
        return values[name] / theory(run)
    return over_theory


def front_speed_over_c0(run: RunResult) -> float:
    """The piston's front speed between its fixed probes z075 and z040 (arrival: half the theory
    pressure, series.contact_time), over c0; as tests/test_physics.py measures it."""
    s, t = run.scene, run.file.time
    height = {p.name: float(p.position[-1]) for p in s.probes}
    arrival = {n: series.contact_time(t, run.probe(n), 0.5 * theory(run)) for n in PISTON_FRONT_PROBES}
    upper, lower = PISTON_FRONT_PROBES
    return (height[upper] - height[lower]) / (arrival[lower] - arrival[upper]) / s.c0


def acoustic(field_name: str) -> Callable[[RunResult], float]:
    """A field of `taichi-sph report`'s acoustic check (analysis.report.acoustic_report)."""
    def of_run(run: RunResult) -> float:
        a = run_report.acoustic_report(run.file)
        if a is None or "error" in a:
            raise ValueError(a["error"] if a else "no acoustic check for this run")
        return float(a[field_name])
    return of_run


def impulse_spread(*runs: RunResult) -> float:
    """max / min - 1 of the P2 impulse (the plain integral of the main peak, report's
    impulse_integral_pa_s) over the runs."""
    values = []
    for run in runs:
        row = next(r for r in run_report.probe_report(run.file) if r["probe"] == PLATE_PROBE)
        if not math.isfinite(row["impulse_integral_pa_s"]):
            raise ValueError(f"no P2 pulse at c0 = {run.scene.c0:g} m/s")
        values.append(row["impulse_integral_pa_s"])
    return max(values) / min(values) - 1


def _dam_break(run: RunResult) -> dambreak.DamBreak:
    d = run_report.dambreak_report(run.file)
    if d is None:
        raise ValueError("the run is no dam break")
    return d


def front_worst(aligned: bool) -> Callable[[RunResult], float]:
    """|Z - Z_MM| / Z_MM at the worst of Martin & Moyce's points within T = 1 ... 3, on their
    clock (aligned) or the run's (analysis.dambreak.compare_front)."""
    def of_run(run: RunResult) -> float:
        d = _dam_break(run)
        worst = (d.aligned if aligned else d.comparison).worst
        if worst is None:
            raise ValueError("no Martin & Moyce point inside the window before the front reached the wall")
        return abs(worst.error)
    return of_run


def wall_peak_mbar(probe: str) -> Callable[[RunResult], float]:
    def of_run(run: RunResult) -> float:
        p = next((w for w in _dam_break(run).probes if w.name == probe), None)
        if p is None or not math.isfinite(p.peak):
            raise ValueError(f"no peak at the wall probe {probe}")
        return p.peak / dambreak.PA_PER_MBAR
    return of_run


def matrix_case_report(run: RunResult) -> matrix.CaseReport:
    return matrix.case_report(run.file, load_reference())


def p2_over_experiment(run: RunResult) -> float:
    peak = matrix_case_report(run).peak(matrix.ACOUSTIC_PROBE)
    if peak is None or peak.ratio_experiment is None:
        raise ValueError("no P2 peak or no experiment for this case")
    return peak.ratio_experiment


def p2_peak_bar(run: RunResult) -> float:
    peak = matrix_case_report(run).peak(matrix.ACOUSTIC_PROBE)
    if peak is None or peak.sim_bar is None:
        raise ValueError("no P2 peak")
    return peak.sim_bar


def matrix_goals_met(*runs: RunResult) -> float:
    """How many of matrix-report's accuracy goals (matrix.goal_checks) the runs meet."""
    return float(sum(bool(g.met) for run in runs for g in matrix.goal_checks(matrix_case_report(run))))


EDGE_PROBES_3D = ("P1", "P3", "Y1", "Y3")  # plate3d's probes 0.1 m from the centre on the two axes


SEED_LATE = 0.028  # the seed's last top view, 28 ms after contact (its Fig. 24)


def edge_spread_3d(run: RunResult) -> float:
    """max / min - 1 of the four edge probes' peaks of a symmetric plate3d run."""
    peaks = [float(run.probe(n).max()) for n in EDGE_PROBES_3D]
    return max(peaks) / min(peaks) - 1


def centre_over_edges_3d(run: RunResult) -> float:
    """The centre's peak (P2) over the largest of the four edge probes' peaks."""
    return float(run.probe("P2").max()) / max(float(run.probe(n).max()) for n in EDGE_PROBES_3D)


def splash_height_mm(run: RunResult) -> float:
    """The splash's height (analysis/splash.py) at the seed's last top view, in mm."""
    (row,) = splash.splash_report(run.file, [SEED_LATE])
    return row["height_m"] * 1e3


def splash_spread(*runs: RunResult) -> float:
    """max / min - 1 over the runs of the splash's height and front at 28 ms, the larger of the two."""
    rows = [splash.splash_report(run.file, [SEED_LATE])[0] for run in runs]
    spreads = []
    for key in ("height_m", "front_m"):
        values = [r[key] for r in rows]
        if min(values) <= 0:
            raise ValueError(f"no splash {key[:-2]} at 28 ms in one of the runs")
        spreads.append(max(values) / min(values) - 1)
    return max(spreads)


def mean_log_ratio(*runs: RunResult) -> float:
    """Mean over the runs of |ln(P2 peak / experiment)|, the runs without an experiment left out."""
    peaks = [matrix_case_report(run).peak(matrix.ACOUSTIC_PROBE) for run in runs]
    return series.mean_abs_log(None if p is None else p.ratio_experiment for p in peaks)


def acoustic_extreme(field_name: str, pick: Callable) -> Callable[..., float]:
    """min or max over the runs of a field of the acoustic check (acoustic)."""
    def of_run(*runs: RunResult) -> float:
        return float(pick(acoustic(field_name)(run) for run in runs))
    return of_run


def p2_rise_time_ms(run: RunResult) -> float:
    """P2's rise from the start of its main pulse (a tenth of the peak) to the peak, in ms
    (analysis.series.pulse_impulse, as `taichi-sph report` gives it)."""
    row = next(r for r in run_report.probe_report(run.file) if r["probe"] == matrix.ACOUSTIC_PROBE)
    if not math.isfinite(row["rise_time"]):
        raise ValueError("no P2 pulse")
    return row["rise_time"] * 1e3


def edge_over_centre(run: RunResult) -> float:
    """The larger edge-probe peak (P1, P3) over the centre's (P2), each the impact window's peak."""
    report = matrix_case_report(run)
    peaks = [report.peak(n) for n in (matrix.ACOUSTIC_PROBE, *matrix.EDGE_PROBES)]
    if any(p is None or p.sim_bar is None for p in peaks):
        raise ValueError("a plate probe has no peak")
    return max(p.sim_bar for p in peaks[1:]) / peaks[0].sim_bar


def p2_impulse_over_experiment(run: RunResult) -> float:
    """The seed's impulse of P2's main pulse over the experiment's (seed Table 5, pure water);
    a lower bound where the pulse had not fallen back within the impact window."""
    impulse = next(i for i in matrix_case_report(run).impulses if i.probe == matrix.ACOUSTIC_PROBE)
    if impulse.ratio_experiment is None:
        raise ValueError("no P2 impulse or no experiment for this case")
    return impulse.ratio_experiment


def gas_piston(field_name: str) -> Callable[[RunResult], float]:
    """A gas piston's peak (or its time) over the theory's (analysis.report.gas_piston_report)."""
    def of_run(run: RunResult) -> float:
        g = run_report.gas_piston_report(run.file)
        if g is None or "error" in g:
            raise ValueError(f"no gas piston peak ({(g or {}).get('error', 'the run is no gas piston')})")
        return g[f"peak_{field_name}"] / g[f"theory_{field_name}"]
    return of_run


def still_air_tank(run: RunResult) -> float:
    """hydrostatic2d_air: the mid-depth probe's late mean over rho0 g (H - z) - 1."""
    s = run.scene
    late = run.file.time > 0.6 * s.time.end
    expected = s.fluid.rho0 * s.fluid.gravity * (s.water_surface - s.probes[0].position[-1])
    return float(run.probe(s.probes[0].name)[late].mean() / expected - 1.0)
