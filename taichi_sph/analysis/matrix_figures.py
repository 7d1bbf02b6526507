"""PNG figures of a plate-impact matrix (analysis/matrix.py's Report), in the seed paper's layout
(matplotlib, Agg).

- pressure-time series at P1-P3 for each run, time shifted so that the first P1 peak is
  t = 0, as the seed's Figs 6, 7 and 17 do (plate2d starts the plate on the surface, the
  seed 0.1 m above it, so only shifted times compare);
- peak pressure against aeration for each velocity and probe, simulation beside the
  experiment and the seed's SPH (Figs 18-20);
- pressure along the plate's bottom face at the moment of the P2 peak (Fig. 8), from the
  particle frame nearest that moment: the fluid particles within one dx below the face.
  Runs without frames (or 3D runs) are skipped with a note.

Figures are drawn on matplotlib.figure.Figure objects (no pyplot), so nothing here touches
a global backend or a display: this works headless and beside any other matplotlib user.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from taichi_sph.analysis import series
from taichi_sph.analysis.matrix import CaseReport, Report
from taichi_sph.analysis.reference_tables import same_velocity
from taichi_sph.units import MS_PER_S, PA_PER_BAR, PERCENT

__all__ = ["plot_series", "plot_peaks_against_aeration", "plot_plate_pressure", "write_plots"]

DPI = 120  # resolution of every PNG
SERIES_SIZE = (7.0, 4.0)  # inches
PANEL_SIZE = (4.0, 3.5)  # inches per probe panel
PROFILE_SIZE = (7.0, 4.0)  # inches
REFERENCE_STYLE = {"experiment": dict(marker="s", linestyle="--", color="tab:gray"),
                   "seed SPH": dict(marker="^", linestyle=":", color="tab:green")}
SIM_STYLE = dict(marker="o", linestyle="-", color="tab:blue")
LINE_STYLES = ("-", "--", ":", "-.")  # P1 and P3 coincide in a symmetric impact: keep both visible
# A profile frame farther from the P2 peak than this fraction of the acoustic time
# (plate half width / c0) shows a different moment: say so.
FRAME_OFFSET_FRACTION = 0.25


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    return path


def _case_title(case: CaseReport) -> str:
    return (f"V = {case.velocity:g} m/s, aeration {case.aeration * PERCENT:g} %, "
            f"c0 = {case.c0:g} m/s ({case.path.name})")


# --------------------------------------------------------------------------- time series


def _time_origin(case: CaseReport, notes: list[str]) -> float:
    """The first P1 peak (the seed's t = 0), or 0 with a note when P1 has none."""
    t, p1 = case.run.time, case.run.probes.get("P1")
    if p1 is not None and len(p1) >= 2 and np.max(p1) > 0:
        return series.first_peak_time(t, p1)
    notes.append(f"{case.path.name}: P1 never loaded, series plotted from the start of the run")
    return 0.0


def plot_series(case: CaseReport, path: Path, notes: list[str]) -> Path | None:
    """P1-P3 (every probe) pressure against time from the first P1 peak."""
    t = case.run.time
    if len(t) < 2:
        notes.append(f"{case.path.name}: fewer than 2 probe samples, no time series")
        return None
    t0 = _time_origin(case, notes)
    fig = Figure(figsize=SERIES_SIZE)
    ax = fig.add_subplot()
    for (name, p), style in zip(case.run.probes.items(), itertools.cycle(LINE_STYLES)):
        ax.plot((t - t0) * MS_PER_S, p / PA_PER_BAR, style, label=name, linewidth=1.0)
    ax.set_xlabel("t - t(first P1 peak) (ms)")
    ax.set_ylabel("gauge pressure (bar)")
    ax.set_title(_case_title(case), fontsize="small")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return _save(fig, path)


# --------------------------------------------------------------------------- peaks vs aeration


def _reference_curve(report: Report, velocity: float, probe: str, column: str) -> tuple[list, list]:
    rows = sorted((r for r in report.reference.peaks if same_velocity(r.velocity, velocity) and r.probe == probe),
                  key=lambda r: r.aeration)
    pairs = [(r.aeration * PERCENT, getattr(r, column)) for r in rows if getattr(r, column) is not None]
    return [a for a, _ in pairs], [v for _, v in pairs]


def plot_peaks_against_aeration(report: Report, velocity: float, path: Path) -> Path:
    """One panel per probe: peak (bar) against aeration (%), simulation, experiment, seed."""
    cases = sorted((c for c in report.cases if same_velocity(c.velocity, velocity)),
                   key=lambda c: c.aeration)
    probes = list(dict.fromkeys(p.probe for c in cases for p in c.peaks))
    fig = Figure(figsize=(PANEL_SIZE[0] * len(probes), PANEL_SIZE[1]))
    axes = fig.subplots(1, len(probes), squeeze=False, sharey=True)[0]
    for ax, probe in zip(axes, probes):
        sim = [(c.aeration * PERCENT, c.peak(probe).sim_bar) for c in cases
               if c.peak(probe) is not None and c.peak(probe).sim_bar is not None]
        ax.plot([a for a, _ in sim], [v for _, v in sim], label="this SPH", **SIM_STYLE)
        for label, column in (("experiment", "experiment_bar"), ("seed SPH", "seed_sph_bar")):
            xs, ys = _reference_curve(report, velocity, probe, column)
            ax.plot(xs, ys, label=label, **REFERENCE_STYLE[label])
        ax.set_title(f"{probe}, V = {velocity:g} m/s")
        ax.set_xlabel("aeration (%)")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("peak gauge pressure (bar)")
    axes[0].legend(fontsize="small")
    return _save(fig, path)


# --------------------------------------------------------------------------- plate profile


def _plate_centre_x(case: CaseReport) -> float:
    centre = case.run.scene_values.get("plate.centre")
    if centre is not None:
        return float(np.atleast_1d(centre)[0])
    return float(case.run.scene_values["tank.length"]) / 2


def _nearest_frame(case: CaseReport, moment: float) -> int:
    return int(np.argmin(np.abs(case.run.frame_times() - moment)))


def _plate_profile_unavailable(case: CaseReport) -> str:
    """Why the plate-bottom profile cannot be drawn for this run ('' if it can)."""
    if int(case.run.attrs.get("dim", 2)) != 2:
        return "the plate-bottom profile is drawn for 2D runs only"
    if not case.run.frame_keys:
        return "the file holds no particle frames"
    p2 = case.peak("P2")
    if p2 is None or p2.time is None:
        return "no P2 series to time the profile"
    return ""


def plot_plate_pressure(case: CaseReport, path: Path, notes: list[str]) -> Path | None:
    """Pressure of the fluid particles within one dx below the plate bottom against x, in the
    frame nearest the P2 peak."""
    why = _plate_profile_unavailable(case)
    if why:
        notes.append(f"{case.path.name}: plate-bottom profile skipped: {why}")
        return None
    p2_time = case.peak("P2").time
    frame = case.run.frame(_nearest_frame(case, p2_time))
    if "plate_bottom" not in frame or "position" not in frame or "pressure" not in frame:
        notes.append(f"{case.path.name}: plate-bottom profile skipped: the frame has no plate_bottom/position/pressure")
        return None
    dx = float(case.run.scene_values["resolution.dx"])
    half_width = float(case.run.scene_values["plate.width"]) / 2
    x_centre, bottom = _plate_centre_x(case), float(frame["plate_bottom"])
    x, y = frame["position"][:, 0], frame["position"][:, 1]
    active = frame["active"].astype(bool) if "active" in frame else np.ones(len(x), dtype=bool)
    under = active & (y <= bottom) & (y >= bottom - dx) & (np.abs(x - x_centre) <= half_width)
    if not np.any(under):
        notes.append(f"{case.path.name}: plate-bottom profile skipped: no fluid within one dx below the plate "
                     f"at t = {float(frame['time']) * MS_PER_S:.3f} ms")
        return None
    offset = abs(float(frame["time"]) - p2_time)
    if offset > FRAME_OFFSET_FRACTION * half_width / case.c0:
        notes.append(f"{case.path.name}: the frame nearest the P2 peak is {offset * MS_PER_S:.3f} ms away from it; "
                     f"write frames more often (--set output.frame_every=...) for a profile at the peak")
    order = np.argsort(x[under])
    fig = Figure(figsize=PROFILE_SIZE)
    ax = fig.add_subplot()
    ax.plot((x[under][order] - x_centre), frame["pressure"][under][order] / PA_PER_BAR, "o-", markersize=3)
    ax.set_xlabel("x from the plate centre (m)")
    ax.set_ylabel("particle pressure (bar)")
    ax.set_xlim(-half_width, half_width)
    ax.set_title(f"{_case_title(case)}\nframe t = {float(frame['time']) * MS_PER_S:.3f} ms "
                 f"(P2 peak at {p2_time * MS_PER_S:.3f} ms)", fontsize="small")
    ax.grid(True, alpha=0.3)
    return _save(fig, path)


# --------------------------------------------------------------------------- all of them


def _unique(path: Path, used: set[Path]) -> Path:
    """path, or path with _2, _3, ... before the suffix if an earlier figure took it."""
    candidate, n = path, 1
    while candidate in used:
        n += 1
        candidate = path.with_name(f"{path.stem}_{n}{path.suffix}")
    used.add(candidate)
    return candidate


def write_plots(report: Report, out_dir: str | Path, notes: list[str] | None = None) -> list[Path]:
    """Write every figure of the report (analysis.matrix) as PNG into out_dir; return their paths.
    Figures that cannot be drawn are left out with a line appended to `notes` (when given)."""
    notes = notes if notes is not None else []
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    used: set[Path] = set()
    written: list[Path | None] = []
    for case in report.cases:
        stem = case.path.stem
        written.append(plot_series(case, _unique(out_dir / f"series_{stem}.png", used), notes))
        written.append(plot_plate_pressure(case, _unique(out_dir / f"plate_pressure_{stem}.png", used), notes))
    for velocity in report.velocities():
        name = f"peaks_vs_aeration_V{velocity:g}.png"
        written.append(plot_peaks_against_aeration(report, velocity, _unique(out_dir / name, used)))
    return [p for p in written if p is not None]
