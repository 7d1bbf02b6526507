"""The reference tables' one reader: where they are, and their rows.

The experiments' and the seed paper's tables ship in taichi_sph/studies/reference/*.csv (a data
folder, no module); $TAICHI_SPH_REFERENCE_DIR points elsewhere. Every reader of them finds and
parses them here: the dam break's analysis (Martin & Moyce, Lobovsky et al.) and the seed's
tables of the studies (studies/reference.py). numpy-free, so any layer from analysis up may use it.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

from taichi_sph.errors import ReferenceDataError

__all__ = ["REFERENCE_ENV", "SHIPPED_DIR", "reference_dir", "csv_rows", "optional_float"]

REFERENCE_ENV = "TAICHI_SPH_REFERENCE_DIR"
SHIPPED_DIR = Path(__file__).resolve().parents[1] / "studies" / "reference"  # installed with the package


def reference_dir() -> Path:
    """Where the reference tables live: $TAICHI_SPH_REFERENCE_DIR, else the copies shipped with
    the package (taichi_sph/studies/reference)."""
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
