"""Reports over run files: peak pressure, its time, and the pressure impulses per probe; for a
dam-break run (no plate, dry floor beyond tank.water_length) also the surge front against
Martin & Moyce and the wall probes against Lobovsky et al. (dambreak.py), with its figures."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taichi_sph.analysis import dambreak, gas_piston, series, splash


def probe_report(run_file, threshold_fraction: float = 0.1) -> list[dict]:
    """One row per probe: peak (Pa), its time (s), the seed's impulse 1/2 P_max (dt_rise + dt_fall)
    and the plain time integral of the main peak (Pa s); for plate scenes also the impact peak,
    the largest pressure before the tank floor's echo returns (series.impact_window)."""
    rows = []
    t = run_file.time
    for name, p in run_file.probes.items():
        row = dict(probe=name, samples=len(p), peak_pa=float("nan"), peak_time=float("nan"),
                   impulse_seed_pa_s=float("nan"), impulse_integral_pa_s=float("nan"))
        if len(p) >= 2 and np.max(p) > 0:
            imp = series.pressure_impulse(t, p, threshold_fraction=threshold_fraction)
            row.update(peak_pa=imp.peak.value, peak_time=imp.peak.time, impulse_seed_pa_s=imp.seed,
                       impulse_integral_pa_s=imp.integral, rise_time=imp.rise_time, fall_time=imp.fall_time)
        sv = run_file.scene_values
        if "plate.velocity" in sv and len(p) >= 2:
            window = series.impact_window(t, p, float(sv.get("fluid.rho0", 1000.0)), float(run_file.attrs["c0"]),
                                            float(sv["plate.velocity"]), float(sv["tank.water_depth"]))
            if window.sum() >= 2:
                i = int(np.flatnonzero(window)[np.argmax(p[window])])
                row.update(impact_peak_pa=float(p[i]), impact_peak_time=float(t[i]))
        rows.append(row)
    return rows


def acoustic_report(run_file) -> dict | None:
    """The acoustic check (series.acoustic_check) at the on-plate probe nearest the plate
    centre, with the relief from the nearer plate edge: a dict of its fields and the probe's
    name, or {"probe", "error"} when the series cannot give it; None without a plate.

    V is the scene's plate.velocity. A plate that follows plate.velocity_table (a ramp, say)
    is checked against that nominal speed, and the dict names the table (`velocity_table`)."""
    sv = run_file.scene_values
    if "plate.velocity" not in sv:
        return None
    riding = [name for name in run_file.probes if bool(sv.get(f"probes.{name}.on_plate", False))]
    if not riding:
        return None
    probe = min(riding, key=lambda n: float(np.linalg.norm(np.atleast_1d(sv[f"probes.{n}.position"]))))
    extents = [float(sv["plate.width"])] + ([float(sv["plate.depth"])] if sv.get("plate.depth") is not None else [])
    velocity = float(sv["plate.velocity"])
    try:
        check = series.acoustic_check(run_file.time, run_file.probes[probe], float(sv.get("fluid.rho0", 1000.0)),
                                        float(run_file.attrs["c0"]), velocity, min(extents) / 2)
    except ValueError as exc:
        return dict(probe=probe, error=str(exc))
    result = dict(probe=probe, t_contact=check.t_contact, t_relief=check.t_relief, mean_pa=check.mean,
                  theory_pa=check.theory, ratio=check.ratio, peak_pa=check.peak, overshoot=check.overshoot,
                  velocity_ms=velocity)
    if sv.get("plate.velocity_table"):
        result["velocity_table"] = str(sv["plate.velocity_table"])
    return result


def acoustic_line(acoustic: dict) -> str:
    if "error" in acoustic:
        return f"acoustic check at {acoustic['probe']}: not possible ({acoustic['error']})"
    a = acoustic
    return (f"acoustic check at {a['probe']}: mean {a['mean_pa'] / 1e5:.3f} bar over "
            f"{a['t_contact'] * 1e3:.3f}-{a['t_relief'] * 1e3:.3f} ms = {a['ratio']:.3f} of rho0 c0 V (1 + 2V/c0) "
            f"= {a['theory_pa'] / 1e5:.3f} bar; peak {a['peak_pa'] / 1e5:.3f} bar, overshoot {a['overshoot']:.3f}"
            + (f" (V = {a['velocity_ms']:g} m/s is plate.velocity; the plate follows {a['velocity_table']})"
               if "velocity_table" in a else ""))


# --------------------------------------------------------------------------- gas piston

GAS_PISTON_PROBE = "air"  # the probe in the trapped air whose peak the theory predicts


def gas_piston_report(run_file) -> dict | None:
    """The gas piston's peak air pressure and its time from the start (probe `air`, gauge)
    against the theory (gas_piston.theory); None when the run is no gas piston (an air layer
    under a water column set moving by fluid.initial_speed)."""
    sv = run_file.scene_values
    if sv.get("air.side") != "below" or float(sv.get("fluid.initial_speed", 0.0)) <= 0:
        return None
    if GAS_PISTON_PROBE not in run_file.probes:
        return dict(error=f"no probe named {GAS_PISTON_PROBE!r} in the trapped air")
    theory = gas_piston.theory(float(sv.get("fluid.rho0", 1000.0)), float(sv["tank.water_depth"]),
                               float(sv["fluid.initial_speed"]), float(sv.get("air.pressure", 101325.0)),
                               float(sv["air.layer"]), float(sv.get("air.gamma", 1.4)))
    p = run_file.probes[GAS_PISTON_PROBE]
    result = dict(probe=GAS_PISTON_PROBE, impact_number=theory.impact_number, theory_pa=theory.peak_gauge_pa,
                  theory_time_s=theory.peak_time_s, peak_pa=float("nan"), peak_time_s=float("nan"))
    if len(p):
        k = int(np.argmax(p))
        result.update(peak_pa=float(p[k]), peak_time_s=float(run_file.time[k]))
        if k == len(p) - 1:
            result["error"] = "the air pressure still rises at the run's end: time.end is too short for the peak"
    return result


def gas_piston_line(g: dict) -> str:
    if "theory_pa" not in g:
        return f"gas piston: not possible ({g['error']})"
    line = (f"gas piston (S = {g['impact_number']:.3f}): peak air pressure {g['peak_pa'] / 1e5:.4f} bar at "
            f"{g['peak_time_s'] * 1e3:.3f} ms; theory {g['theory_pa'] / 1e5:.4f} bar at "
            f"{g['theory_time_s'] * 1e3:.3f} ms ({series.relative_error(g['peak_pa'], g['theory_pa']):+.2%}, "
            f"{series.relative_error(g['peak_time_s'], g['theory_time_s']):+.2%})")
    return line + (f"; note: {g['error']}" if "error" in g else "")


# --------------------------------------------------------------------------- dam break


def dambreak_report(run_file, threshold_fraction: float = 0.1,
                    window: float = dambreak.IMPACT_WINDOW) -> dambreak.DamBreak | None:
    """The dam-break analysis of a run file (dambreak.analyse over its frames and wall probes),
    or None when the run is no dam break."""
    sv = run_file.scene_values
    column = dambreak.column_of(sv)
    if column is None:
        return None
    frames = (run_file.frame(k) for k in range(len(run_file.frame_keys)))
    walls = []
    for name, p in run_file.probes.items():
        position = np.atleast_1d(np.asarray(sv.get(f"probes.{name}.position", ()), dtype=float))
        if position.size and dambreak.is_wall_probe(position, bool(sv.get(f"probes.{name}.on_plate", False)), column):
            walls.append((name, float(position[-1]), run_file.time, p))
    return dambreak.analyse(column, frames, walls, threshold_fraction=threshold_fraction, window=window)


def dambreak_lines(d: dambreak.DamBreak) -> list[str]:
    c, cmp = d.column, d.comparison
    lines = [f"dam break: column a = {c.length:g} m long, H = {c.depth:g} m high (H/a = {c.aspect:.3g}), "
             f"far wall at x = {c.tank_length:g} m; front = farthest particle within {c.floor_band:g} m of the "
             f"floor before a gap of 2 h = {2 * c.h:g} m, {len(d.front.time)} frames"]
    if math.isfinite(d.wall_arrival):
        lines.append(f"  front at the far wall (within {c.floor_band:g} m of it) at t = {d.wall_arrival:.4f} s "
                     f"(t sqrt(g/H) = {float(c.lobovsky_time(d.wall_arrival)):.3f}, T = t sqrt(2g/a) = "
                     f"{float(c.martin_moyce_time(d.wall_arrival)):.3f})")
    elif len(d.front.time):
        lines.append(f"  the front did not reach the far wall by the last frame (t = {d.front.time[-1]:.4f} s, "
                     f"x = {d.front.x[-1]:.4g} m)")
    lines.append(f"  front against Martin & Moyce (1952), T = {cmp.window[0]:g}...{cmp.window[1]:g}"
                 + ("" if cmp.comparable else " [not their column: see the note]") + ":")
    for k in (d.comparison, d.aligned):
        clock = (f"on their clock (T + {k.shift:.3f}: Z = {dambreak.MARTIN_MOYCE_ANCHOR_Z:g} at their T)"
                 if k.aligned else "T from the release")
        worst = k.worst
        if worst is None:
            lines.append(f"    {clock}: no reference point in the window before the front reached the wall")
            continue
        lines.append(f"    {clock}: {len(k.points)} points, mean |Z - Z_MM| / Z_MM = {100 * k.mean_abs_error:.1f} "
                     f"%, worst {100 * worst.error:+.1f} % at T = {worst.T:.3f} (Z {worst.Z_run:.3f} against "
                     f"{worst.Z_reference:.3f}, their {worst.column_width_in:g} in column)")
    windowed = bool(d.probes) and d.probes[0].window > 0
    if d.probes:
        window = f"over {1e3 * d.probes[0].window:g} ms"
        mean_heads = f" {'mean ' + window + ' (mbar)':>23} {'at (s)':>8}" if windowed else ""
        lines.append(f"  {'wall probe':>10} {'z (mm)':>7} {'peak (mbar)':>12} {'t_peak (s)':>11} "
                     f"{'t* = t sqrt(g/H)':>17} {'onset (s)':>10}{mean_heads} {'experiment (mbar)':>26} "
                     f"{'in band':>8}")
    for p in d.probes:
        experiment, inside = "", ""
        if p.sensor is not None:
            band = p.sensor.band()
            median = "" if p.sensor.peak_median is None else f"{p.sensor.peak_median / dambreak.PA_PER_MBAR:.1f}"
            experiment = f"S{p.sensor.sensor} {median}" + (
                f" [{band[0] / dambreak.PA_PER_MBAR:.0f}-{band[1] / dambreak.PA_PER_MBAR:.0f}]" if band else "")
            verdicts = {None: "-", True: "yes", False: "no"}
            inside = verdicts[p.within_band()]
            if windowed:
                inside += f"/{verdicts[p.within_band(windowed=True)]}"
        means = (f" {p.windowed_peak / dambreak.PA_PER_MBAR:23.1f} {p.windowed_peak_time:8.4f}" if windowed else "")
        lines.append(f"  {p.name:>10} {1e3 * p.height:7.1f} {p.peak / dambreak.PA_PER_MBAR:12.1f} "
                     f"{p.peak_time:11.4f} {float(c.lobovsky_time(p.peak_time)):17.3f} {p.onset_time:10.4f}"
                     f"{means} {experiment:>26} {inside:>8}")
    if windowed:
        lines.append(f"  mean {window}: the largest mean of the probe's series over that time (report --window)")
    if any(p.sensor is not None for p in d.probes):
        lines.append("  experiment: Lobovsky et al. (2014), H = 300 mm, 100 repeats: median [2.5-97.5 % band] "
                     "of the first impact's peak (analysis/reference/lobovsky_2014.csv)"
                     + ("; in band: the peak / the mean" if windowed else ""))
    lines += [f"  note: {n}" for n in d.notes]
    return lines


# Figures in matrix-report's style (analysis/matrix_figures.py: Agg figures, 120 dpi, the run in blue
# circles, the experiment in grey squares); repeated here because this layer cannot import it.
DPI = 120
FRONT_SIZE = (7.0, 4.0)  # inches
WALL_PANEL_SIZE = (7.0, 2.2)  # inches per wall probe
RUN_STYLE = dict(marker="o", linestyle="-", color="tab:blue", markersize=3)
EXPERIMENT_STYLE = dict(marker="s", linestyle="none", color="tab:gray")
SERIES_MARKERS = ("s", "^", "v", "D")  # one per Martin & Moyce series


def _save(fig, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    FigureCanvasAgg(fig)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    return path


def plot_dambreak_front(d: dambreak.DamBreak, path: str | Path, title: str = "",
                        reference: tuple[dambreak.MartinMoycePoint, ...] | None = None) -> Path:
    """Z = x/a against T = t sqrt(2g/a): the run's front beside Martin & Moyce's two series,
    the comparison window shaded and the far wall dashed."""
    from matplotlib.figure import Figure
    c = d.column
    reference = dambreak.load_martin_moyce() if reference is None else reference
    fig = Figure(figsize=FRONT_SIZE)
    ax = fig.add_subplot()
    ax.axvspan(*d.comparison.window, color="tab:green", alpha=0.08, label="checked window")
    T, Z = c.martin_moyce_time(d.front.time), d.front.x / c.length
    ax.plot(T, Z, label=f"this SPH, dx = {c.dx:g} m, T from the release", **RUN_STYLE)
    if math.isfinite(d.aligned.shift):
        ax.plot(T + d.aligned.shift, Z, color="tab:blue", linestyle="--", linewidth=1.0,
                label=f"the same on their clock (T {d.aligned.shift:+.3f})")
    widths = sorted({r.column_width_in for r in reference}, reverse=True)
    for width, marker in zip(widths, itertools.cycle(SERIES_MARKERS)):
        rows = [r for r in reference if r.column_width_in == width]
        ax.plot([r.T for r in rows], [r.Z for r in rows], label=f"Martin & Moyce 1952, a = {width:g} in",
                **{**EXPERIMENT_STYLE, "marker": marker})
    ax.axhline(c.tank_length / c.length, color="black", linestyle="--", linewidth=0.8, label="far wall")
    ax.set_xlabel("T = t sqrt(2 g / a)")
    ax.set_ylabel("Z = x / a")
    ax.set_xlim(0.0, max(4.0, float(c.martin_moyce_time(d.front.time[-1])) if len(d.front.time) else 4.0))
    ax.set_title(title or f"surge front, a = {c.length:g} m, H/a = {c.aspect:.3g}", fontsize="small")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    return _save(fig, path)


def plot_dambreak_wall(d: dambreak.DamBreak, time: np.ndarray, probes: dict[str, np.ndarray],
                       path: str | Path, title: str = "") -> Path | None:
    """One panel per wall probe: its pressure (mbar) against time, the experiment's median
    (dashed) and its published band (shaded) across the run, and the front's arrival (dotted)."""
    from matplotlib.figure import Figure
    if not d.probes:
        return None
    fig = Figure(figsize=(WALL_PANEL_SIZE[0], WALL_PANEL_SIZE[1] * len(d.probes)))
    axes = fig.subplots(len(d.probes), 1, squeeze=False, sharex=True)[:, 0]
    start = d.wall_arrival - 0.05 if math.isfinite(d.wall_arrival) else float(time[0])
    shown = time >= start
    for ax, p in zip(axes, d.probes):
        ax.plot(time[shown], probes[p.name][shown] / dambreak.PA_PER_MBAR, color="tab:blue", linewidth=0.8,
                label=f"{p.name}, z = {1e3 * p.height:g} mm")
        if p.window > 0 and np.sum(shown) >= 2:
            centres, means = series.running_mean(time[shown], probes[p.name][shown], p.window)
            ax.plot(centres, means / dambreak.PA_PER_MBAR, color="tab:orange", linewidth=1.2,
                    label=f"mean over {1e3 * p.window:g} ms")
        if p.sensor is not None:
            band = p.sensor.band()
            if band is not None:
                ax.axhspan(band[0] / dambreak.PA_PER_MBAR, band[1] / dambreak.PA_PER_MBAR, color="tab:gray",
                           alpha=0.3, label=f"Lobovsky sensor {p.sensor.sensor}, {p.sensor.band_name()}")
            if p.sensor.peak_median is not None:
                ax.axhline(p.sensor.peak_median / dambreak.PA_PER_MBAR, color="tab:gray", linestyle="--",
                           label="Lobovsky median peak")
        if math.isfinite(d.wall_arrival):
            ax.axvline(d.wall_arrival, color="black", linestyle=":", linewidth=0.8, label="front at the wall")
        ax.set_ylabel("p (mbar)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", loc="upper right")
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(title or "pressure on the far wall", fontsize="small")
    return _save(fig, path)


def write_dambreak_figures(d: dambreak.DamBreak, run_file, out_dir: str | Path | None = None) -> list[Path]:
    """The front and wall-pressure figures of a dam-break run, as <run>_front.png and
    <run>_wall.png in out_dir (default: beside the run file)."""
    path = Path(run_file.path)
    out_dir = Path(out_dir) if out_dir is not None else path.parent
    written = [plot_dambreak_front(d, out_dir / f"{path.stem}_front.png", title=f"{path.name}: surge front"),
               plot_dambreak_wall(d, run_file.time, run_file.probes, out_dir / f"{path.stem}_wall.png",
                                  title=f"{path.name}: pressure on the far wall")]
    return [p for p in written if p is not None]


# --------------------------------------------------------------------------- the whole report


@dataclass
class RunReport:
    """Everything `taichi-sph report` says about one run file (run_report); as_dict is its JSON."""

    run_file: object
    probes: list[dict]
    acoustic: dict | None
    dam_break: dambreak.DamBreak | None
    plate_map: object | None
    gas_piston: dict | None = None
    splash: list[dict] | None = None
    figures: list[Path] = field(default_factory=list)
    figure_error: str = ""

    def as_dict(self) -> dict:
        """The dict `taichi-sph report --json` prints."""
        out = dict(file=str(self.run_file.path), status=self.run_file.attrs.get("status"), probes=self.probes)
        if self.acoustic is not None:
            out["acoustic"] = self.acoustic
        if self.gas_piston is not None:
            out["gas_piston"] = self.gas_piston
        if self.dam_break is not None:
            out["dam_break"] = dict(dambreak.as_dict(self.dam_break), figures=[str(f) for f in self.figures])
            if self.figure_error:
                out["dam_break"]["figure_error"] = self.figure_error
        if self.splash is not None:
            out["splash"] = dict(definition=SPLASH_DEFINITION, frames=self.splash)
        if self.plate_map is not None and len(self.plate_map.time):
            k = self.plate_map.at_peak()
            out["plate_map"] = dict(maps=len(self.plate_map.time), peak_time=float(self.plate_map.time[k]),
                                    peak_pa=float(self.plate_map.pressure[k].max()))
        return out


SPLASH_DEFINITION = (
    "lifted water: active particles whose centre is above the still surface z0 (tank.water_depth above the "
    "water's base); droplets: lifted particles with no other particle in the 3^d cells of side dx around "
    "their own, left out of the rest; height: the largest z - z0 (height_p99: its 99th percentile); "
    "front: the largest distance beyond the plate's footprint, max_k(|x_k - c_k| - a_k) (centre c, half "
    "sizes a), of the lifted water risen at least half the height; reach: the same over all the lifted water")


def splash_lines(rows: list[dict]) -> str:
    """The splash rows as report prints them, a line per frame."""
    return "\n".join(f"splash at t = {r['time'] * 1e3:.2f} ms: height {r['height_m'] * 1e3:.1f} mm above the still "
                     f"surface, front {r['front_m'] * 1e3:.1f} mm and reach {r['reach_m'] * 1e3:.1f} mm beyond "
                     f"the plate's edge; {r['lifted']} particles lifted, {r['droplets']} droplets" for r in rows)


def splash_times(run_file) -> list[float]:
    """The frames the splash is reported at by default: the scene's output.frame_times and the last frame."""
    asked = [float(t) for t in np.atleast_1d(run_file.scene_values.get("output.frame_times", []))]
    last = [float(run_file.frame_times()[-1])] if run_file.frame_keys else []
    return sorted(set(asked + last))


def run_report(run_file, threshold_fraction: float = 0.1, window: float = 0.0, figures: bool = True,
               times: list[float] | None = None) -> RunReport:
    """The probe rows, the acoustic check, the gas piston's, the dam break's analysis (with its two figures beside
    the run file when `figures`; a figure that cannot be written is noted, not raised), the splash of a
    plate run at the frames nearest `times` (default splash_times) and the plate map of a run file.
    `window` (s): the dam break's windowed wall peaks (0: none)."""
    dam_break = dambreak_report(run_file, threshold_fraction=threshold_fraction, window=window)
    report = RunReport(run_file=run_file, probes=probe_report(run_file, threshold_fraction=threshold_fraction),
                       acoustic=acoustic_report(run_file), dam_break=dam_break, plate_map=run_file.plate_map(),
                       gas_piston=gas_piston_report(run_file),
                       splash=splash.splash_report(run_file, splash_times(run_file) if times is None else times))
    if dam_break is not None and figures:
        try:
            report.figures = write_dambreak_figures(dam_break, run_file)
        except OSError as exc:
            report.figure_error = (f"the dam-break figures could not be written beside {run_file.path} "
                                   f"({exc.strerror or exc})")
    return report
