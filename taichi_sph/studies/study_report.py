"""The study's table and its outputs, from the rows its runs gave (studies/study.py runs them).

Each case's measures (MEASURES); spread (each value against the finest dx's), richardson (the
extrapolation from the three finest resolutions, an Extrapolation), measure_rows (a row per
run and measure with its reference, discretisation error, model error and spread),
extrapolations (the fit per curve of an EXTRAPOLATED measure), dominated and dominance (which
preset's points are cheaper and more accurate); and the outputs: write_csv (COLUMNS in
order), markdown (the rows, the Richardson extrapolations and which preset dominates), plot
(|error| against wall time, a panel per PANELS entry) and write_outputs (all three in OUT_DIR).
Pure functions of numbers: nothing here runs a case.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

from taichi_sph.analysis import series
from taichi_sph.analysis.run_measures import MEASURES, PEAK
from taichi_sph.analysis.tables import markdown_table
from taichi_sph.units import PA_PER_BAR

EXTRAPOLATED = {("plate", PEAK)}


# --------------------------------------------------------------------------- the table

# Two finest values closer than this (relative) are taken as converged: about 100 float32
# epsilons, below which a difference is the f32 solver's rounding rather than the resolution's.
CONVERGED = 1e-5


def spread(values_by_dx: dict[float, float]) -> dict[float, float]:
    """Relative difference of each value from the one at the finest (smallest) dx:
    (v - v_finest) / v_finest; 0 for the finest itself. NaN where v or v_finest is not finite
    or v_finest is 0. An empty dict gives an empty dict."""
    if not values_by_dx:
        return {}
    finest = values_by_dx[min(values_by_dx)]
    out = {}
    for dx, v in values_by_dx.items():
        ok = math.isfinite(v) and math.isfinite(finest) and finest != 0
        out[dx] = (v - finest) / finest if ok else math.nan
    return out


@dataclass(frozen=True)
class Extrapolation:
    """A Richardson extrapolation: `value` f*, the observed `order` p and the refinement
    `ratio` r; where p is undefined, order is NaN, value is the finest dx's and `note` says why."""

    value: float
    order: float
    ratio: float
    note: str = ""

    @property
    def defined(self) -> bool:
        return math.isfinite(self.order)


def richardson(values_by_dx: dict[float, float], converged: float = CONVERGED) -> Extrapolation:
    """Richardson extrapolation from the three finest resolutions of `values_by_dx`.

    With f1, f2, f3 the values at h1 < h2 < h3 and a constant ratio r = h2 / h1 = h3 / h2, the
    observed order is p = log(|f3 - f2| / |f2 - f1|) / log(r) and f* = f1 + (f1 - f2) / (r^p - 1):
    exact for f = f* + C h^p. The order is undefined (NaN; f* = f1, and the note says why) with
    fewer than three finite values, ratios that differ, |f2 - f1| <= converged |f1| (the two
    finest agree: already converged), a sequence that changes direction (non-monotone) or
    one whose finest change is not smaller than the coarser (p <= 0: not converging)."""
    dxs = sorted(values_by_dx)[:3]
    finest = values_by_dx[dxs[0]] if dxs else math.nan
    if len(dxs) < 3:
        return Extrapolation(finest, math.nan, math.nan, f"{len(dxs)} resolution(s), three needed")
    (h1, h2, h3), (f1, f2, f3) = dxs, [values_by_dx[h] for h in dxs]
    if not all(math.isfinite(f) for f in (f1, f2, f3)):
        return Extrapolation(finest, math.nan, math.nan, "a value of the three finest resolutions is missing")
    ratio = h2 / h1
    if not math.isclose(h3 / h2, ratio, rel_tol=1e-6):
        return Extrapolation(f1, math.nan, math.nan,
                             f"refinement ratios differ ({h3 / h2:.4g} and {ratio:.4g}), one ratio needed")
    fine, coarse = f1 - f2, f2 - f3
    if abs(fine) <= converged * abs(f1):
        return Extrapolation(f1, math.nan, ratio, f"converged: the two finest differ by {_rel(fine, f1)}")
    if fine * coarse < 0:
        return Extrapolation(f1, math.nan, ratio, f"non-monotone: changes {_rel(-coarse, f3)} then "
                                                  f"{_rel(-fine, f2)} towards the finest")
    order = math.log(abs(coarse) / abs(fine)) / math.log(ratio) if coarse != 0 else -math.inf
    if order <= 0:
        return Extrapolation(f1, math.nan, ratio, f"not converging: changes {_rel(-coarse, f3)} then "
                                                  f"{_rel(-fine, f2)} towards the finest (observed order {order:.3g})")
    return Extrapolation(f1 + fine / (ratio ** order - 1), order, ratio)


def _rel(change: float, base: float) -> str:
    return f"{100 * change / base:+.3g} %" if base else f"{change:+.3g}"


def _error(value: float, reference: float) -> float:
    if not (math.isfinite(value) and math.isfinite(reference)) or reference == 0:
        return math.nan
    return series.relative_error(value, reference)


def curve_key(row: dict) -> tuple:
    """The curve a measure row belongs to: (case, preset, measure, h/dx, c0, levels)."""
    return (row["case"], row["preset"], row["measure"], float(row["h_over_dx"]), float(row["c0"]),
            int(row.get("levels", 1)))


def measure_rows(runs: list[dict]) -> list[dict]:
    """One row per run and measure (MEASURES[case]) with the reference, the discretisation
    error against it and, for the P2 peak, the model's error against the experiment; a
    curve's rows together, coarse to fine (by case and preset as they first come in `runs`,
    then measure, h/dx, c0 and dx).

    `runs` are the rows of run_case: case, preset, dx, h_over_dx, c0, particles, steps, wall_s,
    compile_s, status, theory, experiment, values {measure: value} and problems {measure:
    reason}. The reference is the theory, or for a measure in EXTRAPOLATED the Richardson value
    of its curve (reference_is "Richardson", and its order; "finest dx" where the order is
    undefined). error = (value - reference) / reference; experiment the run's for the P2 peak
    (NaN for the others) and model_error = (value - experiment) / experiment; spread as
    spread() over the curve; NaN where undefined. `runs` is left alone."""
    rows = []
    for run in runs:
        for m in MEASURES[run["case"]]:
            problem = run.get("problems", {}).get(m)
            status = run["status"] if not problem else f"{run['status']} ({m}: {problem})"
            rows.append(dict(case=run["case"], preset=run["preset"], measure=m, dx=run["dx"],
                             h_over_dx=run["h_over_dx"], c0=run["c0"], levels=int(run.get("levels", 1)),
                             particles=run["particles"],
                             steps=run["steps"], wall_s=run["wall_s"], compile_s=run["compile_s"],
                             value=float(run["values"].get(m, math.nan)), reference=float(run["theory"]),
                             reference_is="theory", order=math.nan,
                             experiment=float(run.get("experiment", math.nan)) if m == PEAK else math.nan,
                             status=status))
    curves: dict[tuple, dict[float, float]] = {}
    for r in rows:
        curves.setdefault(curve_key(r), {})[float(r["dx"])] = r["value"]
    spreads = {key: spread(values) for key, values in curves.items()}
    fits = {key: richardson(values) for key, values in curves.items() if (key[0], key[2]) in EXTRAPOLATED}
    for r in rows:
        key = curve_key(r)
        if key in fits:
            fit = fits[key]
            r.update(reference=fit.value, reference_is="Richardson" if fit.defined else "finest dx", order=fit.order)
        r["error"] = _error(r["value"], r["reference"])
        r["model_error"] = _error(r["value"], r["experiment"])
        r["spread"] = spreads[key][float(r["dx"])]
    first_case = {c: k for k, c in reversed(list(enumerate(r["case"] for r in rows)))}
    first_preset = {p: k for k, p in reversed(list(enumerate(r["preset"] for r in rows)))}
    rows.sort(key=lambda r: (first_case[r["case"]], MEASURES[r["case"]].index(r["measure"]),
                             first_preset[r["preset"]], float(r["h_over_dx"]), float(r["c0"]), int(r["levels"]),
                             -float(r["dx"])))
    return rows


def extrapolations(rows: list[dict]) -> list[dict]:
    """Per curve of a measure in EXTRAPOLATED (rows from measure_rows): its values coarse to
    fine, the Richardson fit and the fit's distance to the experiment (the model's error once
    the discretisation's is taken out)."""
    curves: dict[tuple, list[dict]] = {}
    for r in rows:
        if (r["case"], r["measure"]) in EXTRAPOLATED:
            curves.setdefault(curve_key(r), []).append(r)
    out = []
    for key, members in curves.items():
        values = {float(r["dx"]): r["value"] for r in members}
        fit = richardson(values)
        dxs = sorted(values, reverse=True)
        out.append(dict(case=key[0], preset=key[1], measure=key[2], h_over_dx=key[3], c0=key[4], levels=key[5],
                        dxs=dxs,
                        values=[values[dx] for dx in dxs], fit=fit,
                        model_error=_error(fit.value, members[0]["experiment"])))
    return out


def dominated(better: list[tuple[float, float]], worse: list[tuple[float, float]]) -> int:
    """How many (wall, |error|) points of `worse` some point of `better` dominates: at most the
    same wall time and at most the same error. Points with a non-finite coordinate count as
    neither dominating nor dominated."""
    ok = [(w, e) for w, e in better if math.isfinite(w) and math.isfinite(e)]
    return sum(1 for w, e in worse if math.isfinite(w) and math.isfinite(e)
               and any(bw <= w and be <= e for bw, be in ok))


def dominance(rows: list[dict], better: str = "accurate", worse: str = "seed") -> list[dict]:
    """Per (case, measure, h/dx, c0, levels) where both presets ran: how many of `worse`'s points
    `better` dominates (dominated) and the other way round, over the discretisation errors."""
    points: dict[tuple, dict[str, list[tuple[float, float]]]] = {}
    for r in rows:
        case, preset, m, h, c0, lv = curve_key(r)
        points.setdefault((case, m, h, c0, lv), {}).setdefault(preset, []).append((r["wall_s"], abs(r["error"])))
    out = []
    for (case, m, h, c0, lv), by_preset in points.items():
        if better in by_preset and worse in by_preset:
            b, w = by_preset[better], by_preset[worse]
            out.append(dict(case=case, measure=m, h_over_dx=h, c0=c0, levels=lv, better=better, worse=worse,
                            dominated=dominated(b, w), of=len(w), back=dominated(w, b), of_back=len(b)))
    return out


# --------------------------------------------------------------------------- the outputs


COLUMNS = ("case", "preset", "measure", "dx", "h_over_dx", "c0", "levels", "particles", "steps", "wall_s", "compile_s",
           "value", "reference", "reference_is", "order", "error", "experiment", "model_error", "spread", "status")


def _fmt(value) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.6g}"
    return str(value)


def write_csv(rows: list[dict], path: Path) -> None:
    """The measure rows (measure_rows), COLUMNS in order, pressures in Pa."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([_fmt(r.get(c, "")) for c in COLUMNS])


def _pressure(x: float, case: str) -> str:
    if not math.isfinite(x):
        return "n/a"
    return f"{x / PA_PER_BAR:.4g} bar" if case == "plate" else f"{x:.4g} Pa"


def _pct(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{100 * x:+.2f} %"


def _reference_is(r: dict) -> str:
    if r["reference_is"] == "Richardson":
        return f"Richardson, p = {r['order']:.3g}"
    return r["reference_is"]


def markdown(rows: list[dict], notes: list[str] = ()) -> str:
    """The study as Markdown: the measure rows; the Richardson extrapolations; per measure,
    how many of one preset's points the other dominates."""
    head = ["case", "preset", "measure", "dx (m)", "h/dx", "c0 (m/s)", "levels", "particles", "steps", "wall (s)",
            "value", "reference", "discretisation error", "model error (vs experiment)", "spread", "status"]
    cells = [[r["case"], r["preset"], r["measure"], f"{r['dx']:g}", f"{r['h_over_dx']:g}", f"{r['c0']:g}",
              str(r.get("levels", 1)), str(r["particles"]), str(r["steps"]), f"{r['wall_s']:.3f}",
              _pressure(r["value"], r["case"]),
              f"{_pressure(r['reference'], r['case'])} ({_reference_is(r)})", _pct(r["error"]),
              _pct(r["model_error"]), _pct(r["spread"]), r.get("status", "ok")] for r in rows]
    lines = ["# Error against cost", ""] + ([*notes, ""] if notes else []) + markdown_table(head, cells)
    fits = extrapolations(rows)
    if fits:
        lines += ["", "## Richardson extrapolation", "",
                  "From the three finest resolutions: p = log(|f3 - f2| / |f2 - f1|) / log(r), f1 the finest, "
                  "f* = f1 + (f1 - f2) / (r^p - 1); where the order is undefined the reference is the finest "
                  "value. The model's error is f* against the experiment.", ""]
        head = ["case", "preset", "measure", "h/dx", "c0 (m/s)", "levels", "values, coarse to fine", "r", "order p",
                "extrapolated", "model error (f* vs experiment)", "note"]
        lines += markdown_table(head, [
            [f["case"], f["preset"], f["measure"], f"{f['h_over_dx']:g}", f"{f['c0']:g}", str(f["levels"]),
             " -> ".join(f"{_pressure(v, f['case'])} (dx {dx:g})" for v, dx in zip(f["values"], f["dxs"])),
             f"{f['fit'].ratio:.3g}" if math.isfinite(f["fit"].ratio) else "n/a",
             f"{f['fit'].order:.3g}" if f["fit"].defined else "undefined",
             _pressure(f["fit"].value, f["case"]), _pct(f["model_error"]),
             f["fit"].note or "-"] for f in fits])
    pairs = dominance(rows)
    if pairs:
        lines += ["", "## Which preset dominates", "",
                  "A point dominates another when its wall time and its |discretisation error| are both at most "
                  "the other's.", ""]
        head = ["case", "measure", "h/dx", "c0 (m/s)", "levels", "seed points accurate dominates",
                "accurate points seed dominates"]
        lines += markdown_table(head, [[d["case"], d["measure"], f"{d['h_over_dx']:g}", f"{d['c0']:g}",
                                        str(d["levels"]),
                                        f"{d['dominated']} of {d['of']}", f"{d['back']} of {d['of_back']}"]
                                       for d in pairs])
    return "\n".join(lines) + "\n"


# The plot's panels: (case, measure, which error), the model's error beside the P2 peak's.
PANELS = [("piston", "plateau", "error"), ("piston", "front z075", "error"), ("piston", "front z040", "error"),
          ("plate", "acoustic mean", "error"), ("plate", PEAK, "error"), ("plate", PEAK, "model_error")]
PRESET_COLOURS = {"seed": "tab:blue", "accurate": "tab:orange"}


def _panel_title(case: str, m: str, which: str) -> str:
    if which == "model_error":
        return f"{case}: {m} against the experiment (model)"
    return f"{case}: {m} against " + ("its Richardson value" if (case, m) in EXTRAPOLATED else "theory")


def plot(rows: list[dict], path: Path) -> None:
    """|error| against wall time, log-log: a panel per PANELS entry whose case ran, a curve per
    (preset, h/dx, c0), its colour the preset's, drawn coarse to fine (on a shared machine the
    wall times need not grow with it). Points with no finite non-zero error (the finest where
    it is its own reference) are left out."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    ran = {r["case"] for r in rows}
    panels = [p for p in PANELS if p[0] in ran] or PANELS[:1]
    columns = min(3, len(panels))
    lines = -(-len(panels) // columns)
    fig, axes = plt.subplots(lines, columns, figsize=(4.6 * columns, 3.9 * lines), squeeze=False)
    for ax, (case, m, which) in zip(axes.flat, panels):
        mine = [r for r in rows if r["case"] == case and r["measure"] == m]
        variants = sorted({(float(r["h_over_dx"]), float(r["c0"]), int(r["levels"])) for r in mine})
        curves: dict[tuple, list[tuple[float, float, float]]] = {}
        for r in mine:
            e = r[which]
            if math.isfinite(e) and e != 0 and r["wall_s"] > 0:
                curves.setdefault(curve_key(r), []).append((r["wall_s"], abs(e), r["dx"]))
        for (_, preset, _, h, c0, lv), pts in curves.items():
            pts.sort(key=lambda pt: -pt[2])
            k = variants.index((h, c0, lv))
            label = preset if len(variants) == 1 else f"{preset} (h/dx {h:g}, c0 {c0:g}, levels {lv})"
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="os^vD"[k % 5], linestyle=("-", "--", ":")[k % 3],
                    color=PRESET_COLOURS.get(preset), label=label)
            for w, e, dx in pts:
                ax.annotate(f"{dx:g}", (w, e), textcoords="offset points", xytext=(4, 3), fontsize=7)
        if curves:
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.legend(fontsize=8)
            for axis, span in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
                if span[1] > 10 * span[0]:  # a decade's tick is in view: minor labels would crowd it
                    axis.set_minor_formatter(NullFormatter())
        else:
            ax.text(0.5, 0.5, "no finite errors to plot", ha="center", va="center", transform=ax.transAxes)
        ax.set_title(_panel_title(case, m, which), fontsize=9)
        ax.set_xlabel("wall time without compilation (s)", fontsize=8)
        ax.set_ylabel("|relative error|", fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    fig.suptitle("taichi-sph study: error against cost (points labelled by dx in m)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(rows: list[dict], out_dir: Path, notes: list[str] = ()) -> dict[str, Path]:
    """study.csv, study.md and study.png in out_dir from the measure rows."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = dict(csv=out_dir / "study.csv", md=out_dir / "study.md", png=out_dir / "study.png")
    write_csv(rows, paths["csv"])
    paths["md"].write_text(markdown(rows, notes))
    plot(rows, paths["png"])
    return paths
