"""The reference tables: where they are, their one reader, and the seed paper's plate tables.

The experiments' and the seed paper's tables ship in taichi_sph/analysis/reference/*.csv (a data
folder, no module); $TAICHI_SPH_REFERENCE_DIR points elsewhere. Every reader of them finds and
parses them here: the dam break's analysis (Martin & Moyce, Lobovsky et al.) and the seed's
plate tables below. numpy-free, so any layer from analysis up may use it.

Sdiq, Graham & Hughes report their 2D flat-plate matrix (V = 4, 5, 7 m/s; aeration 0, 0.78,
1.02, 1.6 %) as peak pressures at P1-P3 beside the FROTH experiment (Tables 1-4, with the
sound speed they used at each aeration level) and pressure impulses for pure water
(Table 5). Every study that compares with the seed (the matrix report, the sweep's sound
speeds, the study's plate reference) reads them through load_reference:

    tables = load_reference()
    tables.peak(0.0078, 5.0, "P2").experiment_bar  # 3.32
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from pathlib import Path

from taichi_sph.errors import ReferenceDataError
from taichi_sph.units import PERCENT

__all__ = ["REFERENCE_ENV", "SHIPPED_DIR", "reference_dir", "csv_rows", "optional_float", "PeakReference",
           "ImpulseReference", "ReferenceTables", "same_aeration", "same_velocity", "load_reference"]

REFERENCE_ENV = "TAICHI_SPH_REFERENCE_DIR"
SHIPPED_DIR = Path(__file__).resolve().parent / "reference"  # installed with the package


def reference_dir() -> Path:
    """Where the reference tables live: $TAICHI_SPH_REFERENCE_DIR, else the copies shipped with
    the package (taichi_sph/analysis/reference)."""
    env = os.environ.get(REFERENCE_ENV)
    return Path(env) if env else SHIPPED_DIR


def csv_rows(path: Path) -> list[dict[str, str]]:
    """Rows of a reference CSV; lines starting with '#' are comments. ReferenceDataError when the
    file cannot be read, naming it and how to point elsewhere."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ReferenceDataError(f"reference table {path}: cannot be read ({exc.strerror or exc}); set "
                                 f"{REFERENCE_ENV} to the directory holding {path.name}") from None
    return list(csv.DictReader(line for line in lines if line.strip() and not line.startswith("#")))


def optional_float(path: Path, row: dict[str, str], column: str, scale: float = 1.0) -> float | None:
    """A number from a reference row, times scale; None for an empty cell."""
    text = (row.get(column) or "").strip()
    if not text:
        return None
    try:
        return float(text) * scale
    except ValueError:
        raise ReferenceDataError(f"reference table {path}: {column} = {text!r} is not a number") from None


# --------------------------------------------------------------------------- the seed's plate tables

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
