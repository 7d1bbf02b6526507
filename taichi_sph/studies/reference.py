"""The seed paper's published values, read from the tables that ship with the package.

Sdiq, Graham & Hughes report their 2D flat-plate matrix (V = 4, 5, 7 m/s; aeration 0, 0.78,
1.02, 1.6 %) as peak pressures at P1-P3 beside the FROTH experiment (Tables 1-4, with the
sound speed they used at each aeration level) and pressure impulses for pure water
(Table 5). Those tables live in taichi_sph/studies/reference/*.csv (this module's neighbour
folder: a plain module takes precedence over a folder of data of the same name);
$TAICHI_SPH_REFERENCE_DIR points elsewhere. Every study that compares with the seed (the
matrix report, the sweep's sound speeds, the study's plate reference) reads them here.

    tables = load_reference()
    tables.peak(0.0078, 5.0, "P2").experiment_bar  # 3.32
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from taichi_sph.analysis.reference_tables import REFERENCE_ENV, csv_rows, optional_float, reference_dir
from taichi_sph.errors import ReferenceDataError
from taichi_sph.units import PERCENT

__all__ = [
    "ReferenceDataError",
    "REFERENCE_ENV",
    "PeakReference",
    "ImpulseReference",
    "ReferenceTables",
    "same_aeration",
    "same_velocity",
    "reference_dir",
    "load_reference",
]

PEAKS_CSV = "plate_peak_pressures.csv"
IMPULSES_CSV = "plate_pressure_impulses.csv"
# Aeration fractions closer than this are the same level (the CSV gives 2 decimals of a percent).
AERATION_TOLERANCE = 1.0e-7
# Velocities (m/s) closer than this are the same case.
VELOCITY_TOLERANCE = 1.0e-9


@dataclass(frozen=True)
class PeakReference:
    """One row of seed Tables 1-4: peak gauge pressure (bar), None where nothing was published."""

    aeration: float  # air volume fraction (0.0078 is 0.78 %)
    sound_speed: float  # the c0 the seed used for this aeration level (m/s)
    velocity: float  # m/s
    probe: str
    experiment_bar: float | None
    seed_sph_bar: float | None


@dataclass(frozen=True)
class ImpulseReference:
    """One row of seed Table 5 (pure water): pressure impulse (Pa s)."""

    velocity: float
    probe: str
    experiment_pa_s: float | None
    seed_sph_pa_s: float | None


def same_aeration(a: float, b: float) -> bool:
    """Whether two air volume fractions are the same aeration level."""
    return math.isclose(a, b, rel_tol=0.0, abs_tol=AERATION_TOLERANCE)


def same_velocity(a: float, b: float) -> bool:
    """Whether two plate speeds (m/s) are the same case."""
    return math.isclose(a, b, rel_tol=0.0, abs_tol=VELOCITY_TOLERANCE)


@dataclass(frozen=True)
class ReferenceTables:
    """The seed's Tables 1-5 as read from the reference directory."""

    directory: Path
    peaks: tuple[PeakReference, ...]
    impulses: tuple[ImpulseReference, ...]

    def seed_sound_speeds(self) -> dict[float, float]:
        """Aeration fraction -> the c0 (m/s) the seed used for it, in the order of the table."""
        speeds: dict[float, float] = {}
        for row in self.peaks:
            if not any(same_aeration(row.aeration, a) for a in speeds):
                speeds[row.aeration] = row.sound_speed
        return speeds

    def seed_sound_speed(self, aeration: float) -> float | None:
        return next((c for a, c in self.seed_sound_speeds().items() if same_aeration(a, aeration)), None)

    def peak(self, aeration: float, velocity: float, probe: str) -> PeakReference | None:
        return next((r for r in self.peaks if same_aeration(r.aeration, aeration)
                     and same_velocity(r.velocity, velocity) and r.probe == probe), None)

    def impulse(self, velocity: float, probe: str) -> ImpulseReference | None:
        return next((r for r in self.impulses
                     if same_velocity(r.velocity, velocity) and r.probe == probe), None)


def _required_float(path: Path, row: dict[str, str], column: str) -> float:
    value = optional_float(path, row, column)
    if value is None:
        raise ReferenceDataError(f"reference table {path}: a row has no {column}")
    return value


def load_reference(directory: str | Path | None = None) -> ReferenceTables:
    """Read seed Tables 1-4 (peaks) and 5 (impulses) from `directory` (default reference_dir())."""
    directory = Path(directory) if directory is not None else reference_dir()
    peaks_path, impulses_path = directory / PEAKS_CSV, directory / IMPULSES_CSV
    peaks = tuple(
        PeakReference(aeration=_required_float(peaks_path, r, "aeration_pct") / PERCENT,
                      sound_speed=_required_float(peaks_path, r, "sound_speed_ms"),
                      velocity=_required_float(peaks_path, r, "velocity_ms"),
                      probe=r["probe"].strip(),
                      experiment_bar=optional_float(peaks_path, r, "experiment_bar"),
                      seed_sph_bar=optional_float(peaks_path, r, "seed_sph_bar"))
        for r in csv_rows(peaks_path))
    impulses = tuple(
        ImpulseReference(velocity=_required_float(impulses_path, r, "velocity_ms"),
                         probe=r["probe"].strip(),
                         experiment_pa_s=optional_float(impulses_path, r, "experiment_pa_s"),
                         seed_sph_pa_s=optional_float(impulses_path, r, "seed_sph_pa_s"))
        for r in csv_rows(impulses_path))
    if not peaks:
        raise ReferenceDataError(f"reference table {peaks_path}: no rows")
    return ReferenceTables(directory=directory, peaks=peaks, impulses=impulses)
