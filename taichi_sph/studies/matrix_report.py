"""`taichi-sph matrix-report FILE.h5... --out DIR`: a set of plate-impact runs beside the seed paper
and the experiment.

The report itself (what each run measured against the seed's tables, the accuracy goals, the
Markdown and the CSV) is analysis/matrix.py's, its figures analysis/matrix_figures.py's; this
module reads the run files and holds the command.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable
from pathlib import Path

from taichi_sph.analysis.matrix import DEFAULT_THRESHOLD, Report, build_report, write_report
from taichi_sph.analysis.reference_tables import REFERENCE_ENV, ReferenceTables, load_reference
from taichi_sph.errors import ReferenceDataError, UsageError
from taichi_sph.io.hdf5 import RunFile, read_run

__all__ = ["read_report", "add_parser", "cmd_matrix_report"]


def read_report(files: Iterable[str | Path | RunFile], reference: ReferenceTables | None = None,
                threshold_fraction: float = DEFAULT_THRESHOLD) -> Report:
    """Read every run file (paths or RunFile) and report it against the seed's tables (analysis.matrix)."""
    runs = [f if isinstance(f, RunFile) else read_run(f) for f in files]
    return build_report(runs, reference, threshold_fraction)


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
        report = read_report(args.files, reference=reference, threshold_fraction=args.threshold)
    except (ReferenceDataError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    text = write_report(report, args.out)
    print(text)
    if args.plots:
        from taichi_sph.analysis.matrix_figures import write_plots  # matplotlib loads only when plots are asked for

        notes: list[str] = []
        paths = write_plots(report, args.out, notes=notes)
        print(f"plots: {len(paths)} written to {args.out}")
        for note in notes:
            print(f"  note: {note}")
    return 0
