"""The study's cases and measures: what `taichi-sph study` runs and what it reads from each run.

The two cases (CASES) and their scenes (SCENES); CaseSpec, one run (case, dx, h/dx, c0, end
time, numerics preset) and the overrides that make its scene (a taller tank where the piston's
is too short for dx: piston_height); each case's measures (MEASURES) and how they are taken
from the probe series (measure: piston_value, front_peak, plate_value); and the experiment's
P2 peak that the plate's peak is compared with (plate_reference_pa). The study's description
is in study.py, which re-exports these names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from taichi_sph.analysis import series
from taichi_sph.studies import cases
from taichi_sph.studies.reference import load_reference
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
