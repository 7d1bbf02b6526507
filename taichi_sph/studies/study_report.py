"""The study's outputs from its measure rows: study.csv, study.md and study.png.

write_csv (COLUMNS in order), markdown (the rows, the Richardson extrapolations and which
preset dominates), plot (|error| against wall time, a panel per PANELS entry) and
write_outputs (all three in OUT_DIR). study.py re-exports these names.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from taichi_sph.studies.study_bookkeeping import curve_key, dominance, extrapolations
from taichi_sph.studies.study_cases import EXTRAPOLATED, PEAK
from taichi_sph.studies.tables import markdown_table
from taichi_sph.units import PA_PER_BAR

COLUMNS = ("case", "preset", "measure", "dx", "h_over_dx", "c0", "particles", "steps", "wall_s", "compile_s",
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
    head = ["case", "preset", "measure", "dx (m)", "h/dx", "c0 (m/s)", "particles", "steps", "wall (s)", "value",
            "reference", "discretisation error", "model error (vs experiment)", "spread", "status"]
    cells = [[r["case"], r["preset"], r["measure"], f"{r['dx']:g}", f"{r['h_over_dx']:g}", f"{r['c0']:g}",
              str(r["particles"]), str(r["steps"]), f"{r['wall_s']:.3f}", _pressure(r["value"], r["case"]),
              f"{_pressure(r['reference'], r['case'])} ({_reference_is(r)})", _pct(r["error"]),
              _pct(r["model_error"]), _pct(r["spread"]), r.get("status", "ok")] for r in rows]
    lines = ["# Error against cost", ""] + ([*notes, ""] if notes else []) + markdown_table(head, cells)
    fits = extrapolations(rows)
    if fits:
        lines += ["", "## Richardson extrapolation", "",
                  "From the three finest resolutions: p = log(|f3 - f2| / |f2 - f1|) / log(r), f1 the finest, "
                  "f* = f1 + (f1 - f2) / (r^p - 1); where the order is undefined the reference is the finest "
                  "value. The model's error is f* against the experiment.", ""]
        head = ["case", "preset", "measure", "h/dx", "c0 (m/s)", "values, coarse to fine", "r", "order p",
                "extrapolated", "model error (f* vs experiment)", "note"]
        lines += markdown_table(head, [
            [f["case"], f["preset"], f["measure"], f"{f['h_over_dx']:g}", f"{f['c0']:g}",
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
        head = ["case", "measure", "h/dx", "c0 (m/s)", "seed points accurate dominates",
                "accurate points seed dominates"]
        lines += markdown_table(head, [[d["case"], d["measure"], f"{d['h_over_dx']:g}", f"{d['c0']:g}",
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
        variants = sorted({(float(r["h_over_dx"]), float(r["c0"])) for r in mine})
        curves: dict[tuple, list[tuple[float, float, float]]] = {}
        for r in mine:
            e = r[which]
            if math.isfinite(e) and e != 0 and r["wall_s"] > 0:
                curves.setdefault(curve_key(r), []).append((r["wall_s"], abs(e), r["dx"]))
        for (_, preset, _, h, c0), pts in curves.items():
            pts.sort(key=lambda pt: -pt[2])
            k = variants.index((h, c0))
            label = preset if len(variants) == 1 else f"{preset} (h/dx {h:g}, c0 {c0:g})"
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
