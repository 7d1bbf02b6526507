"""A dam break on a dry floor: the surge front against Martin & Moyce (1952), the pressures on
the downstream wall against Lobovsky et al. (2014). numpy only; the caller reads the run file.

A dam-break run is a scene without a plate whose still water stops short of the far wall
(tank.water_length < tank.length): a column of length a (x from the wall at 0 to a) and height
H. Released at t = 0, it runs along the floor to the wall at x = L.

* The surge front is the farthest wet point on the floor, in each stored particle frame: of the
  active particles within FLOOR_BAND_DX particle spacings of the floor, taken in order of x from
  the back wall, the last one before a gap wider than the kernel support 2h. Particles beyond
  such a gap interact with none behind them: spray thrown ahead, not the wet floor. Martin &
  Moyce plot it as Z = x / a against T = t sqrt(2 g / a) for a column of height 2a (their n^2 =
  H/a = 2); compare_front interpolates the run's Z(T) at their points. Once the front is within
  the floor band of the far wall it can go no farther, so points after that are left out.
  Martin & Moyce could not time the release (a burnt diaphragm): they normalised each record's
  clock to read the same T at Z = 1.44. So the front is compared twice: on the run's own clock
  (T from the release) and on theirs (the run's T shifted so that it reaches Z = 1.44 at the T
  their data give there); the second measures the front's progress without the release's origin.
* A wall probe is a fixed probe (on_plate = false) within dx/2 of the wall at x = L. Its peak
  is the largest pressure of its series over the run, with its time; its onset is the first
  sample at or above threshold_fraction of that peak. With a window > 0 it also has a windowed
  peak, the largest mean of its series over that many seconds (series.windowed_peak): what a
  sensor that averages over that time would read. At coarse dx the lowest sensor's raw peak is
  a sub-millisecond spike, the water hammer of the front's first particles, which the mean
  over a millisecond or more removes (docs/dambreak.md, "The lowest sensor"). Lobovsky et al. give, for each of their
  four sensors, the statistics of the impact peak over 100 repeats (analysis/reference/
  lobovsky_2014.csv); a probe is matched to the sensor at its height when the run is their
  H = 300 mm set-up.

The reference tables ship in taichi_sph/analysis/reference/ and are read through
analysis/reference_tables.py, as the studies' tables are ($TAICHI_SPH_REFERENCE_DIR applies).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taichi_sph.analysis.reference_tables import csv_rows, optional_float, reference_dir
from taichi_sph.analysis.series import windowed_peak
from taichi_sph.errors import ReferenceDataError

MARTIN_MOYCE_CSV = "martin_moyce_1952.csv"
LOBOVSKY_CSV = "lobovsky_2014.csv"

FLOOR_BAND_DX = 2.0  # "on the floor": within this many particle spacings of it
FRONT_WINDOW = (1.0, 3.0)  # the T range of Martin & Moyce's data the front is checked over
MARTIN_MOYCE_ASPECT = 2.0  # their column's height over its length (n^2 = 2)
MARTIN_MOYCE_ANCHOR_Z = 1.44  # the extent of spread at which they normalised each record's clock
ASPECT_TOLERANCE = 0.01  # relative: a column this close to H/a = 2 is theirs
# Lobovsky et al.'s H = 300 mm set-up (m): tank length, column length, water depth
LOBOVSKY_SETUP = (1.61, 0.6, 0.3)
SETUP_TOLERANCE = 1e-3  # m
SENSOR_HEIGHT_TOLERANCE = 1e-3  # m: a wall probe this close to a sensor's height is that sensor
PA_PER_MBAR = 100.0
# s: the wall probes' default averaging window: none (their raw peaks only, which is what the
# experiment's peaks are); `taichi-sph report --window MS` asks for one
IMPACT_WINDOW = 0.0


# --------------------------------------------------------------------------- the column


@dataclass(frozen=True)
class Column:
    """The released water column of a dam-break run, and the tank it runs in (m, m/s^2)."""

    length: float  # a: from the wall at x = 0 to the column's face
    depth: float  # H
    tank_length: float  # L: the far wall
    dx: float
    gravity: float
    h: float  # smoothing length: particles farther apart than 2 h do not interact

    @property
    def aspect(self) -> float:
        """H / a (Martin & Moyce's n^2)."""
        return self.depth / self.length

    @property
    def floor_band(self) -> float:
        return FLOOR_BAND_DX * self.dx

    def martin_moyce_time(self, t):
        """T = t sqrt(2 g / a)."""
        return np.asarray(t, dtype=float) * math.sqrt(2.0 * self.gravity / self.length)

    def lobovsky_time(self, t):
        """t* = t sqrt(g / H)."""
        return np.asarray(t, dtype=float) * math.sqrt(self.gravity / self.depth)

    @property
    def is_martin_moyce(self) -> bool:
        return abs(self.aspect / MARTIN_MOYCE_ASPECT - 1.0) <= ASPECT_TOLERANCE

    @property
    def is_lobovsky(self) -> bool:
        return all(abs(v - ref) <= SETUP_TOLERANCE
                   for v, ref in zip((self.tank_length, self.length, self.depth), LOBOVSKY_SETUP))


def column_of(scene_values: dict) -> Column | None:
    """The dam-break column of a run's scene values ("section.key"), or None when the run is
    no dam break: it has a plate, or its water reaches the far wall."""
    if any(k.startswith("plate.") for k in scene_values):
        return None
    length = float(scene_values["tank.length"])
    water = scene_values.get("tank.water_length")
    if water is None or float(water) >= length:
        return None
    dx = float(scene_values["resolution.dx"])
    return Column(length=float(water), depth=float(scene_values["tank.water_depth"]), tank_length=length, dx=dx,
                  gravity=float(scene_values.get("fluid.gravity", 9.81)),
                  h=float(scene_values.get("resolution.h_over_dx", 1.3)) * dx)


# --------------------------------------------------------------------------- the surge front


def front_position(position: np.ndarray, active: np.ndarray | None, floor_band: float, max_gap: float) -> float:
    """The farthest x of the wet floor: of the active particles within floor_band of the floor
    (z = 0), in order of x, the last before a gap in x wider than max_gap; NaN when none is
    on the floor."""
    position = np.asarray(position, dtype=float)
    on_floor = position[:, -1] <= floor_band
    if active is not None:
        on_floor &= np.asarray(active).astype(bool)
    if not np.any(on_floor):
        return math.nan
    x = np.sort(position[on_floor, 0])
    gaps = np.flatnonzero(np.diff(x) > max_gap)
    return float(x[gaps[0]] if gaps.size else x[-1])


@dataclass(frozen=True)
class FrontSeries:
    """The surge front against time (s, m), one value per particle frame."""

    time: np.ndarray
    x: np.ndarray

    def first_reaching(self, x_target: float) -> float:
        """The time the front first reaches x_target, interpolated between frames; NaN if never."""
        reached = np.flatnonzero(self.x >= x_target)
        if reached.size == 0:
            return math.nan
        k = int(reached[0])
        if k == 0:
            return float(self.time[0])
        x0, x1, t0, t1 = self.x[k - 1], self.x[k], self.time[k - 1], self.time[k]
        return float(t0 + (x_target - x0) * (t1 - t0) / (x1 - x0))


def front_series(frames: Iterable[dict], floor_band: float, max_gap: float) -> FrontSeries:
    """The front in each frame (dicts with time, position and, optionally, active), time-ordered."""
    rows = sorted((float(f["time"]), front_position(f["position"], f.get("active"), floor_band, max_gap))
                  for f in frames)
    return FrontSeries(time=np.array([r[0] for r in rows]), x=np.array([r[1] for r in rows]))


@dataclass(frozen=True)
class MartinMoycePoint:
    column_width_in: float  # their column's width a, inches (their two series)
    T: float
    Z: float


def load_martin_moyce(path: str | Path | None = None) -> tuple[MartinMoycePoint, ...]:
    path = Path(path) if path is not None else reference_dir() / MARTIN_MOYCE_CSV
    rows = csv_rows(path)
    try:
        return tuple(MartinMoycePoint(float(r["column_width_in"]), float(r["T"]), float(r["Z"])) for r in rows)
    except (KeyError, TypeError, ValueError):
        raise ReferenceDataError(f"reference table {path}: expected columns column_width_in,T,Z of numbers") from None


@dataclass(frozen=True)
class FrontPoint:
    column_width_in: float
    T: float
    Z_reference: float
    Z_run: float

    @property
    def error(self) -> float:
        """(Z_run - Z_reference) / Z_reference."""
        return (self.Z_run - self.Z_reference) / self.Z_reference


@dataclass(frozen=True)
class FrontComparison:
    """The run's front at Martin & Moyce's points within the window."""

    window: tuple[float, float]
    points: tuple[FrontPoint, ...]
    T_wall: float  # T (on the clock compared) at which the front reached the far wall's floor band
    comparable: bool  # the run's column is theirs (H/a = 2)
    shift: float = 0.0  # added to the run's T: 0 on its own clock, else the shift to Martin & Moyce's
    aligned: bool = False  # on Martin & Moyce's clock (Z = MARTIN_MOYCE_ANCHOR_Z at their T)

    @property
    def worst(self) -> FrontPoint | None:
        return max(self.points, key=lambda p: abs(p.error)) if self.points else None

    @property
    def mean_abs_error(self) -> float:
        return float(np.mean([abs(p.error) for p in self.points])) if self.points else math.nan


def anchor_time(reference: Iterable[MartinMoycePoint], Z: float = MARTIN_MOYCE_ANCHOR_Z) -> float:
    """The T at which Martin & Moyce's front is at Z: each series interpolated, then averaged."""
    reference = tuple(reference)
    times = []
    for width in sorted({r.column_width_in for r in reference}):
        rows = sorted((r for r in reference if r.column_width_in == width), key=lambda r: r.T)
        zs, ts = np.array([r.Z for r in rows]), np.array([r.T for r in rows])
        if zs[0] <= Z <= zs[-1]:
            times.append(float(np.interp(Z, zs, ts)))
    return float(np.mean(times)) if times else math.nan


def compare_front(front: FrontSeries, column: Column, reference: Iterable[MartinMoycePoint],
                  window: tuple[float, float] = FRONT_WINDOW, aligned: bool = False) -> FrontComparison:
    """The run's Z(T), interpolated linearly between frames, at each reference point with T in
    the window, before the front reached the far wall and within the frames' time span; on the
    run's own clock, or (aligned) on Martin & Moyce's: the run's T shifted so that its front
    reaches Z = MARTIN_MOYCE_ANCHOR_Z at the T their data give there."""
    reference = tuple(reference)
    shift = 0.0
    if aligned:
        t_anchor = front.first_reaching(MARTIN_MOYCE_ANCHOR_Z * column.length)
        shift = anchor_time(reference) - float(column.martin_moyce_time(t_anchor))
    T = column.martin_moyce_time(front.time) + shift
    Z = front.x / column.length
    t_wall = front.first_reaching(column.tank_length - column.floor_band)
    T_wall = float(column.martin_moyce_time(t_wall)) + shift if math.isfinite(t_wall) else math.nan
    last = T_wall if math.isfinite(T_wall) else (float(T[-1]) if len(T) else -math.inf)
    valid = np.isfinite(Z)
    points = []
    if math.isfinite(shift) and np.any(valid):
        for ref in reference:
            if window[0] <= ref.T <= window[1] and T[valid][0] <= ref.T <= last:
                Z_run = float(np.interp(ref.T, T[valid], Z[valid]))
                points.append(FrontPoint(ref.column_width_in, ref.T, ref.Z, Z_run))
    return FrontComparison(window=tuple(window), points=tuple(points), T_wall=T_wall,
                           comparable=column.is_martin_moyce, shift=shift, aligned=aligned)


# --------------------------------------------------------------------------- the wall


@dataclass(frozen=True)
class LobovskySensor:
    """One sensor's impact-peak statistics over 100 repeats (Pa, s); None where not published."""

    sensor: int
    height: float  # m above the floor
    peak_median: float | None
    peak_p2_5: float | None
    peak_p97_5: float | None
    peak_mean: float | None
    peak_std: float | None
    time_mean: float | None
    time_std: float | None

    def band(self) -> tuple[float, float] | None:
        """The published spread of the peak: mean +- one standard deviation where given, else
        the 2.5-97.5 % percentile band."""
        if self.peak_mean is not None and self.peak_std is not None:
            return self.peak_mean - self.peak_std, self.peak_mean + self.peak_std
        if self.peak_p2_5 is not None and self.peak_p97_5 is not None:
            return self.peak_p2_5, self.peak_p97_5
        return None

    def band_name(self) -> str:
        if self.peak_mean is not None and self.peak_std is not None:
            return "mean +- 1 sd"
        return "2.5-97.5 %" if self.band() is not None else ""


def load_lobovsky(path: str | Path | None = None) -> tuple[LobovskySensor, ...]:
    """The sensors of lobovsky_2014.csv (pressures in mbar, times in s, heights in mm there)."""
    path = Path(path) if path is not None else reference_dir() / LOBOVSKY_CSV
    out = []
    for row in csv_rows(path):
        try:
            sensor = int(row["sensor"])
        except (KeyError, TypeError, ValueError):
            raise ReferenceDataError(f"reference table {path}: a row without a sensor number") from None
        height = optional_float(path, row, "height_mm", 1e-3)
        if height is None:
            raise ReferenceDataError(f"reference table {path}: sensor {sensor} has no height_mm")
        mbar = [optional_float(path, row, f"peak_{k}_mbar", PA_PER_MBAR)
                for k in ("median", "p2_5", "p97_5", "mean", "std")]
        out.append(LobovskySensor(sensor, height, *mbar, optional_float(path, row, "time_mean_s"),
                                  optional_float(path, row, "time_std_s")))
    return tuple(out)


@dataclass(frozen=True)
class WallProbe:
    """A probe on the far wall and its pressure series' peak (Pa, s)."""

    name: str
    height: float
    peak: float
    peak_time: float
    onset_time: float  # first sample at or above threshold_fraction of the peak
    sensor: LobovskySensor | None = None
    window: float = 0.0  # s: the windowed peak's averaging time
    windowed_peak: float = math.nan  # Pa: the largest mean over `window` (NaN: series too short)
    windowed_peak_time: float = math.nan  # s: the centre of that window

    def within_band(self, windowed: bool = False) -> bool | None:
        """Whether the peak (the windowed peak) lies in the sensor's published band."""
        band = self.sensor.band() if self.sensor is not None else None
        value = self.windowed_peak if windowed else self.peak
        if band is None or not math.isfinite(value):
            return None
        return band[0] <= value <= band[1]


def is_wall_probe(position, on_plate: bool, column: Column) -> bool:
    """A fixed probe within dx/2 of the far wall."""
    position = np.atleast_1d(np.asarray(position, dtype=float))
    return not on_plate and abs(position[0] - column.tank_length) <= column.dx / 2


def wall_probe(name: str, height: float, time: np.ndarray, pressure: np.ndarray, threshold_fraction: float = 0.1,
               sensors: Iterable[LobovskySensor] = (), window: float = IMPACT_WINDOW) -> WallProbe:
    """The peak of one wall probe's series, its time, its onset, its peak over `window`, and
    the sensor at its height."""
    pressure = np.asarray(pressure, dtype=float)
    sensor = next((s for s in sensors if abs(s.height - height) <= SENSOR_HEIGHT_TOLERANCE), None)
    if len(pressure) == 0 or not np.max(pressure) > 0:
        return WallProbe(name, height, math.nan, math.nan, math.nan, sensor, window)
    i = int(np.argmax(pressure))
    onset = int(np.flatnonzero(pressure >= threshold_fraction * pressure[i])[0])
    mean = windowed_peak(time, pressure, window) if window > 0 and len(pressure) >= 2 else None
    return WallProbe(name, height, float(pressure[i]), float(time[i]), float(time[onset]), sensor, window,
                     math.nan if mean is None else mean.value, math.nan if mean is None else mean.time)


# --------------------------------------------------------------------------- the whole


@dataclass(frozen=True)
class DamBreak:
    """What a dam-break run measured."""

    column: Column
    front: FrontSeries
    comparison: FrontComparison  # on the run's clock
    aligned: FrontComparison  # on Martin & Moyce's
    wall_arrival: float  # s: the front first within the floor band of the far wall (NaN: never)
    probes: tuple[WallProbe, ...]
    notes: tuple[str, ...] = field(default=())


def analyse(column: Column, frames: Iterable[dict], probe_series: Iterable[tuple[str, float, np.ndarray, np.ndarray]],
            threshold_fraction: float = 0.1, reference: Iterable[MartinMoycePoint] | None = None,
            sensors: Iterable[LobovskySensor] | None = None, window: float = IMPACT_WINDOW) -> DamBreak:
    """The front from the frames, its comparison with Martin & Moyce, and the wall probes
    ((name, height, time, pressure) each) with the Lobovsky sensor at their height when the
    run is Lobovsky's set-up."""
    front = front_series(frames, column.floor_band, max_gap=2 * column.h)
    reference = load_martin_moyce() if reference is None else tuple(reference)
    if sensors is None:
        sensors = load_lobovsky() if column.is_lobovsky else ()
    notes = []
    if len(front.time) < 2:
        notes.append("fewer than two particle frames: write frames during the run (output.frame_every) "
                     "for the front against time")
    if not column.is_martin_moyce:
        notes.append(f"the column's H/a = {column.aspect:.3g}, Martin & Moyce's is {MARTIN_MOYCE_ASPECT:g}: "
                     f"their front is shown for orientation, not as this column's reference")
    if not column.is_lobovsky:
        notes.append("not Lobovsky et al.'s H = 300 mm set-up (tank 1.61 m, column 0.6 m x 0.3 m): "
                     "no experimental wall peaks to compare with")
    probes = tuple(wall_probe(name, height, t, p, threshold_fraction, sensors, window)
                   for name, height, t, p in probe_series)
    return DamBreak(column=column, front=front, comparison=compare_front(front, column, reference),
                    aligned=compare_front(front, column, reference, aligned=True),
                    wall_arrival=front.first_reaching(column.tank_length - column.floor_band),
                    probes=probes, notes=tuple(notes))


def as_dict(d: DamBreak) -> dict:
    """The JSON form of a DamBreak (SI units; T and t* the two papers' time scales)."""
    c = d.column

    def comparison(cmp: FrontComparison) -> dict:
        worst = cmp.worst
        return dict(window_T=list(cmp.window), comparable=cmp.comparable, shift_T=cmp.shift, points=len(cmp.points),
                    mean_abs_error=cmp.mean_abs_error, T_wall=cmp.T_wall,
                    errors=[dict(T=p.T, Z_reference=p.Z_reference, Z_run=p.Z_run, error=p.error,
                                 column_width_in=p.column_width_in) for p in cmp.points],
                    worst=None if worst is None else dict(T=worst.T, error=worst.error))

    return dict(
        column=dict(length_m=c.length, depth_m=c.depth, aspect=c.aspect, tank_length_m=c.tank_length,
                    floor_band_m=c.floor_band, front_max_gap_m=2 * c.h, martin_moyce_column=c.is_martin_moyce,
                    lobovsky_setup=c.is_lobovsky),
        front=dict(time_s=d.front.time.tolist(), x_m=d.front.x.tolist(),
                   T=c.martin_moyce_time(d.front.time).tolist(), Z=(d.front.x / c.length).tolist()),
        wall_arrival_s=d.wall_arrival, wall_arrival_T_star=float(c.lobovsky_time(d.wall_arrival)),
        martin_moyce=comparison(d.comparison), martin_moyce_aligned=comparison(d.aligned),
        wall_probes=[dict(probe=p.name, height_m=p.height, peak_pa=p.peak, peak_time_s=p.peak_time,
                          peak_time_T_star=float(c.lobovsky_time(p.peak_time)), onset_time_s=p.onset_time,
                          sensor=None if p.sensor is None else p.sensor.sensor,
                          experiment_median_pa=None if p.sensor is None else p.sensor.peak_median,
                          experiment_band_pa=None if p.sensor is None or p.sensor.band() is None
                          else list(p.sensor.band()),
                          experiment_band=None if p.sensor is None else p.sensor.band_name(),
                          within_band=p.within_band(), window_s=p.window, windowed_peak_pa=p.windowed_peak,
                          windowed_peak_time_s=p.windowed_peak_time,
                          windowed_within_band=p.within_band(windowed=True)) for p in d.probes],
        notes=list(d.notes))
