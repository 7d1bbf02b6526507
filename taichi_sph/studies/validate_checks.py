"""What a row of `taichi-sph validate` is made of, and the built-in rows.

A row (Check) names the runs it reads (SceneRun, HardCaseRun), how a value comes out of them
(a measure: analysis/run_measures.py holds them, over the existing analysis) and its goal
(Within, AtMost, AtLeast, Between; None: recorded only). builtin_checks lists the built-in
rows in the order they run (validate.registry() registers them); a new row is a
`rows.append(Check(...))` in one of the _add_ functions here (validate.py's docstring says what
a Check holds). The registry and the runner are studies/validate.py's, the docs' blocks
studies/validate_docs.py's.

quick: coarse, with the tests' tolerances (a few minutes on two cores); full: the docs'
resolutions and goals (the 12-case matrix with both presets and S1 at dx = 0.00125 make it
hours on two cores).
"""

from __future__ import annotations

import functools
import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from taichi_sph.analysis import dambreak, matrix
from taichi_sph.analysis import run_measures as measures
from taichi_sph.analysis.reference_tables import load_reference, same_aeration
from taichi_sph.studies import cases, cushion_cases, hard_cases, study, sweep
from taichi_sph.units import MS_PER_S, PERCENT

# --------------------------------------------------------------------------- goals


@dataclass(frozen=True)
class Within:
    """|value - target| <= tolerance * |target|."""

    target: float
    tolerance: float

    def met(self, value: float) -> bool:
        return abs(value - self.target) <= self.tolerance * abs(self.target) * (1 + 1e-12)  # 1.05 is within 5 %

    def __str__(self) -> str:
        return f"within {self.tolerance * PERCENT:g} % of {self.target:.4g}"


@dataclass(frozen=True)
class AtMost:
    limit: float

    def met(self, value: float) -> bool:
        return value <= self.limit

    def __str__(self) -> str:
        return f"at most {self.limit:.4g}"


@dataclass(frozen=True)
class AtLeast:
    limit: float

    def met(self, value: float) -> bool:
        return value >= self.limit

    def __str__(self) -> str:
        return f"at least {self.limit:.4g}"


@dataclass(frozen=True)
class Between:
    low: float
    high: float

    def met(self, value: float) -> bool:
        return self.low <= value <= self.high

    def __str__(self) -> str:
        return f"between {self.low:.4g} and {self.high:.4g}"


Goal = Within | AtMost | AtLeast | Between


# --------------------------------------------------------------------------- runs


@dataclass(frozen=True)
class SceneRun(cases.Case):
    """A shipped scene (or .toml path) with `settings` (KEY=VALUE, as `--set`), run to a file."""

    scene: str
    settings: tuple[str, ...] = ()

    def overrides(self) -> list[str]:
        return list(self.settings)

    @property
    def name(self) -> str:
        """scene_<hash of the settings>: the run file's stem (the runs table lists the settings)."""
        digest = hashlib.sha1("\n".join(self.settings).encode()).hexdigest()[:8]
        return f"{Path(self.scene).stem}_{digest}"


@dataclass(frozen=True)
class HardCaseRun(cases.Case):
    """A case of studies.hard_cases (its name) at spacing dx (None: its scene's)."""

    case: str
    dx: float | None = None

    @property
    def scene(self) -> str:
        return hard_cases.CASES[self.case].scene

    def overrides(self) -> list[str]:
        return hard_cases.CASES[self.case].overrides() + ([f"resolution.dx={self.dx:g}"] if self.dx is not None else [])

    @property
    def name(self) -> str:
        """hard_<case>[_dx<dx>]: its outcome's stem."""
        return f"hard_{self.case}" + (f"_dx{self.dx:g}" if self.dx is not None else "")


RunSpec = SceneRun | HardCaseRun


@dataclass(frozen=True)
class Check:
    """One row of the validation (studies/validate.py's docstring says what each field holds)."""

    name: str
    level: str
    cases: tuple[RunSpec, ...]
    measure: Callable[..., float]
    goal: Goal | None
    claim: str
    unit: str = ""  # the value's unit in the table ("" for a ratio)


# --------------------------------------------------------------------------- goals and measures of their own


def lobovsky_band_mbar(sensor: int) -> Between:
    """The published band of a Lobovsky sensor's peak (reference table), as a goal in mbar."""
    s = next(s for s in dambreak.load_lobovsky() if s.sensor == sensor)
    low, high = s.band()
    return Between(low / dambreak.PA_PER_MBAR, high / dambreak.PA_PER_MBAR)


def hard_case_metric(name: str) -> Callable[[hard_cases.Outcome], float]:
    def measure(outcome: hard_cases.Outcome) -> float:
        if outcome.status != "complete":
            raise ValueError(outcome.status)
        return float(outcome.metrics[name])
    return measure


def matrix_goal_count(velocities=sweep.SEED_VELOCITIES, aerations=sweep.SEED_AERATIONS) -> int:
    """The number of matrix-report goals over the matrix: two per case, three more per pure-water case."""
    pure = sum(same_aeration(a, 0.0) for a in aerations)
    return len(velocities) * (2 * len(aerations) + (1 + len(matrix.EDGE_PROBES)) * pure)


# --------------------------------------------------------------------------- the registry

PRESETS = ("seed", "accurate")
NO_FRAMES = "output.frame_every=0"  # first and last frame only: the probe series are what is read
STILL_TANK = "still-tank-2s"


def _add_piston(rows: list[Check], level: str, dx: float, plateau_tolerance: dict[str, float]) -> None:
    """The study's piston (scene V and c0, study.CaseSpec): plateau = the plate probe's mean over
    the last three quarters of the run, the fronts' peaks at the fixed probes."""
    for preset in PRESETS:
        run = SceneRun("piston2d", (*study.CaseSpec("piston", dx, None, None, None, preset).overrides(), NO_FRAMES))
        rows.append(Check(f"piston plateau / theory ({preset})", level, (run,),
                          measures.study_measure("piston", "plateau"),
                          Within(1.0, plateau_tolerance[preset]),
                          "README, Scenes (p = rho0 c0 V (1 + 2V/c0)); tests/test_physics.py (5 %); "
                          "docs/accuracy.md, error against wall time (accurate, dx = 0.01: -0.93 %)"))
        rows.append(Check(f"piston front speed / c0 ({preset})", level, (run,), measures.front_speed_over_c0,
                          Within(1.0, 0.05),
                          "README, Scenes (front speed c0); tests/test_physics.py (5 %)"))
        if preset == "accurate":
            for probe in study.PISTON_FRONT_PROBES:
                rows.append(Check(f"piston front peak at {probe} / theory (accurate)", level, (run,),
                                  measures.study_measure("piston", f"front {probe}"), AtMost(1.10),
                                  "docs/accuracy.md, goals for the accurate preset (front <= 1.10)"))


def _add_plate(rows: list[Check], level: str, runs: dict[str, SceneRun], goals: dict[str, tuple[Goal, Goal]],
               claim: str) -> None:
    for preset, run in runs.items():
        mean_goal, overshoot_goal = goals[preset]
        rows.append(Check(f"plate V = 4 pure: acoustic mean / theory at P2 ({preset})", level, (run,),
                          measures.acoustic("ratio"), mean_goal, claim))
        rows.append(Check(f"plate V = 4 pure: overshoot at P2 ({preset})", level, (run,),
                          measures.acoustic("overshoot"),
                          overshoot_goal, claim))


def _add_impulse(rows: list[Check], level: str, dx: float) -> None:
    runs = tuple(SceneRun("plate2d", ("numerics.preset=accurate", f"resolution.dx={dx!r}", "plate.velocity=4.0",
                                      "fluid.aeration=0.0", f"fluid.c0={c0!r}", "time.end=0.003", NO_FRAMES))
                 for c0 in (200.0, 600.0, 1480.0))
    rows.append(Check("P2 impulse over c0 = 200, 600, 1480 m/s: max / min - 1 (accurate)", level, runs,
                      measures.impulse_spread,
                      AtMost(0.10), "docs/accuracy.md, centre impulse over c0 within 10 %"))


def _add_still_tank(rows: list[Check], level: str, dx: float, claim: str) -> None:
    run = HardCaseRun(STILL_TANK, dx)
    rows.append(Check("still tank 2 s: worst probe / rho0 g (H - z) - 1", level, (run,),
                      hard_case_metric("worst_pressure_error"), Between(-0.10, 0.10), claim))
    rows.append(Check("still tank 2 s: surface drift (dx)", level, (run,), hard_case_metric("surface_drift_dx"),
                      AtMost(0.1), claim))
    rows.append(Check("still tank 2 s: largest speed / sqrt(g H)", level, (run,),
                      hard_case_metric("max_speed_over_sqrt_gh"), AtMost(0.005), claim))


def _add_plate3d(rows: list[Check], level: str, dx: float, claim: str) -> None:
    """plate3d (the accurate preset, to 30 ms after contact) at dx: its symmetry, its centre and its splash."""
    run = SceneRun("plate3d", (f"resolution.dx={dx!r}",))
    rows.append(Check(f"plate3d dx = {dx:g}: the four edge probes' peaks, max / min - 1", level, (run,),
                      measures.edge_spread_3d, AtMost(0.005), claim))
    rows.append(Check(f"plate3d dx = {dx:g}: P2 peak over the edge probes' largest", level, (run,),
                      measures.centre_over_edges_3d, AtLeast(1.0), claim))
    rows.append(Check(f"plate3d dx = {dx:g}: splash height 28 ms after contact (mm)", level, (run,),
                      measures.splash_height_mm, AtLeast(1.0), claim, unit="mm"))


MARTIN_MOYCE = ("tank.water_length=0.3", "tank.water_depth=0.6", "fluid.c0=50", "time.end=0.45")


def _add_front(rows: list[Check], level: str, dx: float, goals: tuple[Goal, Goal], claim: str) -> None:
    run = SceneRun("dambreak2d", (*MARTIN_MOYCE, f"resolution.dx={dx!r}"))
    their, own = goals
    rows.append(Check("dam-break front on Martin & Moyce's clock: worst relative error of Z", level, (run,),
                      measures.front_worst(aligned=True), their, claim))
    rows.append(Check("dam-break front on the run's own clock: worst relative error of Z", level, (run,),
                      measures.front_worst(aligned=False), own, claim))


def matrix_label(velocity: float, aeration: float, c0: float | None = None) -> str:
    """The case part of a matrix row's name: 'V = 4, aeration 0.78 %, c0 122' (no c0 for the air)."""
    text = f"V = {velocity:g}, aeration {aeration * PERCENT:g} %"
    return text if c0 is None else f"{text}, c0 {c0:g}"


def matrix_row(model: str, velocity: float, aeration: float, c0: float | None, what: str) -> str:
    """A matrix row's name; studies/validate_docs.py finds the rows by it. model: a numerics
    preset, "air" (plate2d_air at dx = AIR_MATRIX_DX) or "cushion" (the lumped cushion on
    plate2d_air's constants, analysis/cushion.py)."""
    if model == "cushion":
        return f"cushion matrix {matrix_label(velocity, aeration)}: {what} (lumped cushion)"
    if model == "cushion-square":
        return f"cushion matrix {matrix_label(velocity, aeration)}: {what} (lumped cushion, square plate)"
    if model == "air":
        return f"air matrix {matrix_label(velocity, aeration)}, dx = {AIR_MATRIX_DX:g}: {what} (air)"
    return f"matrix {matrix_label(velocity, aeration, c0)}: {what} ({model})"


def mean_log_ratio_row(model: str) -> str:
    return f"matrix: mean |ln(P2 / experiment)| over the cases with an experiment ({model})"


def acoustic_range_row(model: str, field_name: str, water: str, end: str) -> str:
    """'matrix, pure water: acoustic mean / theory at P2, lowest (seed)' and the like."""
    what = {"ratio": "acoustic mean / theory at P2", "overshoot": "overshoot at P2"}[field_name]
    return f"matrix, {water}: {what}, {end} ({model})"


SHAPE_MODELS = ("accurate", "air")  # the models whose pulse shape the air's docs compare


def _add_experiment_rows(rows: list[Check], model: str, cases: list, runs: list[SceneRun], pure_goal: Goal | None,
                         claim: str, aerated_goal: Goal | None = None) -> None:
    """Each case's P2 peak (bar, recorded) and P2 / experiment (pure water against pure_goal,
    aerated against aerated_goal), then the mean |ln| over the cases; for the air, P2's impulse
    over the experiment's in pure water (within IMPULSE_GOAL)."""
    reference = load_reference()
    for case, run in zip(cases, runs, strict=True):
        c0 = None if model == "air" else case.c0
        rows.append(Check(matrix_row(model, case.velocity, case.aeration, c0, "P2 peak (bar)"), "full", (run,),
                          measures.p2_peak_bar, None, "README, Results at a glance", unit="bar"))
        experiment = reference.peak(case.aeration, case.velocity, matrix.ACOUSTIC_PROBE)
        if experiment is not None and experiment.experiment_bar is not None:
            pure = same_aeration(case.aeration, 0.0)
            rows.append(Check(matrix_row(model, case.velocity, case.aeration, c0, "P2 peak / experiment"), "full",
                              (run,), measures.p2_over_experiment, pure_goal if pure else aerated_goal, claim))
            if model == "air" and pure:
                rows.append(Check(matrix_row(model, case.velocity, case.aeration, c0, "P2 impulse / experiment"),
                                  "full", (run,), measures.p2_impulse_over_experiment, IMPULSE_GOAL,
                                  "docs/air.md (goal +-20 %; a lower bound where the pulse outlasts the impact "
                                  "window)"))
        if model in SHAPE_MODELS:
            rows.append(Check(matrix_row(model, case.velocity, case.aeration, c0, "P2 rise time (ms)"), "full", (run,),
                              measures.p2_rise_time_ms, None, "docs/air.md, what the air changes", unit="ms"))
            rows.append(Check(matrix_row(model, case.velocity, case.aeration, c0, "edge / centre peak"), "full", (run,),
                              measures.edge_over_centre, None,
                              "docs/air.md, what the air changes (the experiment's edges "
                              "reach the centre in 7 of 8 aerated cases)"))
    rows.append(Check(mean_log_ratio_row(model), "full", tuple(runs), measures.mean_log_ratio,
                      AtMost(MEAN_LOG_GOAL) if model == "air" else None,
                      "README, Results at a glance" + ("; docs/air.md (goal 0.15)" if model == "air" else "")))


def _add_matrix(rows: list[Check], dx: float) -> dict[str, SceneRun]:
    """The 12-case matrix with each preset; returns the V = 4 pure-water run of each preset."""
    v4_pure = {}
    goal_count = matrix_goal_count()
    cases = sweep.matrix_cases()
    for preset in PRESETS:
        runs = [SceneRun("plate2d", (f"numerics.preset={preset}", f"resolution.dx={dx!r}", *case.overrides()))
                for case in cases]
        v4_pure[preset] = next(r for c, r in zip(cases, runs) if c.velocity == 4.0 and same_aeration(c.aeration, 0))
        _add_experiment_rows(rows, preset, cases, runs, Within(1.0, matrix.PEAK_TOLERANCE),
                             "docs/reproduction.md, accuracy goals (pure water: 10 %)")
        for water, chosen in (("pure water", [r for c, r in zip(cases, runs) if same_aeration(c.aeration, 0)]),
                              ("aerated", [r for c, r in zip(cases, runs) if not same_aeration(c.aeration, 0)])):
            for field_name in ("ratio", "overshoot"):
                for end, pick in (("lowest", min), ("highest", max)):
                    rows.append(Check(acoustic_range_row(preset, field_name, water, end), "full", tuple(chosen),
                                      measures.acoustic_extreme(field_name, pick), None,
                                      "README, Results at a glance; docs/reproduction.md, docs/accuracy.md"))
        rows.append(Check(f"matrix: matrix-report goals met, of {goal_count} ({preset})", "full", tuple(runs),
                          measures.matrix_goals_met, AtLeast(goal_count), "README, Results at a glance"))
    return v4_pure


def _add_gas_piston(rows: list[Check], level: str, dx: float, impact_numbers: tuple[float, ...], peak: float,
                    time: float, claim: str) -> None:
    """The gas piston (scenes/gaspiston2d.toml, K = 1 m, D = 0.3 m) at each impact number S."""
    for s in impact_numbers:
        speed = math.sqrt(s * 101325.0 * 0.3 / 1000.0)
        run = SceneRun("gaspiston2d", (f"resolution.dx={dx}", f"fluid.initial_speed={speed:.6g}", NO_FRAMES))
        rows.append(Check(f"gas piston S = {s:g}: peak air pressure / theory", level, (run,), measures.gas_piston("pa"),
                          Within(1.0, peak), claim))
        rows.append(Check(f"gas piston S = {s:g}: time to the peak / theory", level, (run,),
                          measures.gas_piston("time_s"),
                          Within(1.0, time), claim))


GAS_PISTON_FULL = (0.01, (0.5, 1.0, 3.0, 5.0))  # dx and the impact numbers S of the full level
AIR_MATRIX_DX = 0.02  # the air model's matrix (docs/air.md): the resolution its runs afford here
MEAN_LOG_GOAL = 0.15  # mean |ln(P2 / experiment)| over the cases with an experiment, the air model's goal
PEAK_GOAL = Within(1.0, 0.30)  # the air's and the cushion's P2 against the experiment, every case
IMPULSE_GOAL = Within(1.0, 0.20)  # their P2 impulse against the experiment's (pure water, seed Table 5)


def _add_air(rows: list[Check], level: str) -> None:
    """The still tank under air, and the seed's matrix through the air against the experiment
    (docs/air.md: no goal met today)."""
    if level == "quick":
        rows.append(Check("still tank under air: mid-depth probe / rho0 g (H - z) - 1", level,
                          (SceneRun("hydrostatic2d_air", ()),), measures.still_air_tank, Between(-0.05, 0.05),
                          "tests/test_air.py (measured +2.5 %)"))
        return
    cases = sweep.matrix_cases()
    runs = [SceneRun("plate2d_air", (f"plate.velocity={c.velocity:g}", f"fluid.aeration={c.aeration:g}",
                                     f"resolution.dx={AIR_MATRIX_DX:g}", NO_FRAMES)) for c in cases]
    _add_experiment_rows(rows, "air", cases, runs, PEAK_GOAL, "docs/air.md (goal +-30 %)", PEAK_GOAL)


CUSHION_STATE = {  # the state at the cushion's peak, in the docs' units
    "gap_um": lambda peak: peak.gap_m * 1e6,
    "delay_ms": lambda peak: (peak.peak_time_s - peak.contact_time_s) * MS_PER_S,
}


@functools.cache
def cushion_case(velocity: float, aeration: float, shape: str = "strip") -> cushion_cases.CushionCase:
    """The lumped cushion on plate2d_air's constants at (V, aeration) (analysis/cushion.py); shape
    "square": the experiment's square plate of the same width."""
    scene = SceneRun("plate2d_air", (f"plate.velocity={velocity:g}", f"fluid.aeration={aeration:g}")).load_scene()
    return cushion_cases.case(scene, shape=shape)


def cushion_measure(velocity: float, aeration: float, field_name: str,
                    shape: str = "strip") -> Callable[[], float]:
    def measure() -> float:
        result = cushion_case(velocity, aeration, shape)
        value = CUSHION_STATE[field_name](result.peak) if field_name in CUSHION_STATE else getattr(result, field_name)
        if value is None:
            raise ValueError(f"no experiment for the cushion's {field_name}")
        return float(value)
    return measure


def cushion_mean_log_ratio(shape: str = "strip") -> Callable[[], float]:
    def measure() -> float:
        return cushion_cases.mean_log_ratio([cushion_case(c.velocity, c.aeration, shape)
                                             for c in sweep.matrix_cases()])
    return measure


def _add_cushion(rows: list[Check]) -> None:
    """The lumped cushion over the seed's matrix against the experiment (no run: numpy, seconds):
    the 2D strip of the scene's plate (its state at the peak recorded too), then the experiment's
    plate, a square of the same side (docs/air.md, the lumped cushion)."""
    reference = load_reference()
    for shape, model in (("strip", "cushion"), ("square", "cushion-square")):
        if shape == "strip":
            claims = ("docs/air.md, the lumped cushion (goal +-30 %, the air model's)",
                      "docs/air.md, the lumped cushion (goal +-20 %)",
                      "README, Results at a glance; docs/air.md (goal 0.15)")
        else:
            claims = ("docs/air.md, the lumped cushion, the square plate",) * 3
        for case in sweep.matrix_cases():
            v, a = case.velocity, case.aeration
            if shape == "strip":
                for what, field_name, unit in (("P2 peak (bar)", "peak_bar", "bar"),
                                               ("gap at the peak (um)", "gap_um", "um"),
                                               ("peak after the nominal contact h0 / V (ms)", "delay_ms", "ms")):
                    rows.append(Check(matrix_row(model, v, a, None, what), "full", (),
                                      cushion_measure(v, a, field_name), None, "docs/air.md, the lumped cushion",
                                      unit=unit))
            experiment = reference.peak(a, v, matrix.ACOUSTIC_PROBE)
            if experiment is not None and experiment.experiment_bar is not None:
                rows.append(Check(matrix_row(model, v, a, None, "P2 peak / experiment"), "full", (),
                                  cushion_measure(v, a, "ratio", shape), PEAK_GOAL, claims[0]))
            if same_aeration(a, 0.0):
                rows.append(Check(matrix_row(model, v, a, None, "P2 impulse / experiment"), "full", (),
                                  cushion_measure(v, a, "impulse_ratio", shape), IMPULSE_GOAL, claims[1]))
        rows.append(Check(mean_log_ratio_row(model), "full", (), cushion_mean_log_ratio(shape), AtMost(MEAN_LOG_GOAL),
                          claims[2]))


def builtin_checks() -> list[Check]:
    """The built-in rows, in the order they run; validate.registry() registers them once."""
    rows: list[Check] = []
    # quick: coarse, the tests' tolerances (a few minutes on two cores)
    _add_piston(rows, "quick", 0.04, {"seed": 0.05, "accurate": 0.05})
    seed_plate = SceneRun("plate2d", (*study.CaseSpec("plate", 0.04, None, None, None, "seed").overrides(),
                                      "time.cfl=0.2", NO_FRAMES))  # C = 0.2 at dx = 0.04: tests/test_physics.py
    accurate_plate = SceneRun("plate2d", (*study.CaseSpec("plate", 0.04, None, None, None, "accurate").overrides(),
                                          NO_FRAMES))
    _add_plate(rows, "quick", {"seed": seed_plate, "accurate": accurate_plate},
               {"seed": (Within(1.0, 0.10), AtMost(1.8)), "accurate": (Within(1.0, 0.07), AtMost(1.10))},
               "tests/test_physics.py, tests/test_numerics_presets.py (dx = 0.04)")
    _add_impulse(rows, "quick", 0.04)
    _add_still_tank(rows, "quick", 0.04, "docs/hard-cases.md, still-tank-2s (dx = 0.04)")
    _add_front(rows, "quick", 0.02, (AtMost(0.10), AtMost(0.25)),
               "tests/test_dambreak.py (their clock, dx = 0.02: 10 %); docs/dambreak.md (the run's clock, "
               "dx = 0.01 and 0.005: worst 17.6 and 20.7 %)")
    _add_gas_piston(rows, "quick", 0.02, (1.0,), 0.02, 0.02, "tests/test_air.py (dx = 0.02: -0.38 %, +0.21 %)")
    _add_air(rows, "quick")
    _add_plate3d(rows, "quick", 0.04, "tests/test_splash.py (dx = 0.04)")
    # full: the docs' resolutions and goals
    _add_piston(rows, "full", 0.01, {"seed": 0.05, "accurate": 0.02})
    _add_gas_piston(rows, "full", *GAS_PISTON_FULL, 0.05, 0.10, "docs/air.md (within 5 % and 10 %)")
    _add_air(rows, "full")
    _add_cushion(rows)
    v4_pure = _add_matrix(rows, 0.01)
    _add_plate(rows, "full", v4_pure,
               {"seed": (Within(1.0, matrix.MEAN_TOLERANCE_PURE), AtMost(matrix.OVERSHOOT_LIMIT)),
                "accurate": (Within(1.0, 0.03), AtMost(1.10))},
               "docs/reproduction.md (seed: 5 %, 1.2); docs/accuracy.md (accurate: 3 %, 1.10)")
    _add_impulse(rows, "full", 0.02)
    _add_still_tank(rows, "full", None, "docs/hard-cases.md, still-tank-2s")
    _add_front(rows, "full", 0.005, (AtMost(0.05), AtMost(0.05)), "docs/dambreak.md, front within 5 % at dx = 0.005")
    _add_plate3d(rows, "full", 0.01, "docs/3d.md (the seed's case)")
    rows.append(Check("plate3d splash at 28 ms, dx = 0.02 against 0.01: max / min - 1 of height and front", "full",
                      (SceneRun("plate3d", ("resolution.dx=0.02",)), SceneRun("plate3d", ("resolution.dx=0.01",))),
                      measures.splash_spread, AtMost(0.10), "docs/3d.md, the splash converged within 10 %"))
    rows.append(Check("dam break S1 peak (mbar), dx = 0.00125", "full",
                      (SceneRun("dambreak2d", ("resolution.dx=0.00125", "time.end=0.44")),),
                      measures.wall_peak_mbar("S1"),
                      lobovsky_band_mbar(1), "docs/dambreak.md, S1 inside Lobovsky's band at dx = 0.00125",
                      unit="mbar"))
    return rows
