"""The README's two pictures, from the main job's output:

    .venv/bin/taichi-sph run plate2d --force --movie renders/plate2d.mp4 --stills 0.01,0.019,0.0232,0.0338
    .venv/bin/python docs/images/make_images.py [renders]

impact.png: the four stills, two by two, each at 0.625 of its size, in a 256-colour palette
of the renderer's own colours (216 steps of viridis, 36 greys for the text, the wall and plate
colours): the file is a third of a full-colour PNG's, without the bands that a palette fitted
to the picture (median cut) leaves in the smooth pressure field.
p2_vs_experiment.png: the pressure at the plate centre (P2) against time, the impact and the
whole run, with the peak measured in the FROTH drop tests and the seed SPH's peak
(taichi_sph/analysis/reference/plate_peak_pressures.csv, V = 4 m/s, pure water).
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from PIL import Image

from taichi_sph.io.hdf5 import read_run
from taichi_sph.render import colours
from taichi_sph.units import MS_PER_S, PA_PER_BAR

HERE = Path(__file__).resolve().parent
REFERENCE = HERE.parents[1] / "taichi_sph" / "studies" / "reference" / "plate_peak_pressures.csv"
STILLS = (0.01, 0.019, 0.0232, 0.0338)
SCALE = 0.625  # each still's share of its size in the montage (1280 x 720 -> 800 x 450)
IMPACT_WINDOW_MS = 1.5  # the left panel: the impact


def renderer_palette() -> Image.Image:
    """A palette image of the renderer's colours: viridis, greys, wall, plate, white."""
    greys = np.repeat(np.linspace(0, 255, 36).round().astype(np.uint8)[:, None], 3, axis=1)
    extra = np.array([colours.WALL, colours.PLATE, colours.TANK_EDGES, colours.BACKGROUND], dtype=np.uint8)
    table = np.concatenate([colours.lut(colours.COLORMAP, 216), greys, extra])
    assert len(table) == 256
    palette = Image.new("P", (1, 1))
    palette.putpalette(table.ravel().tolist())
    return palette


def montage(folder: Path, out: Path) -> None:
    tiles = [Image.open(folder / f"plate2d_t{t:.4f}.png").convert("RGB") for t in STILLS]
    w, h = (round(SCALE * v) for v in tiles[0].size)
    sheet = Image.new("RGB", (2 * w, 2 * h), "white")
    for k, tile in enumerate(tiles):
        sheet.paste(tile.resize((w, h), Image.LANCZOS), ((k % 2) * w, (k // 2) * h))
    sheet.quantize(palette=renderer_palette(), dither=Image.Dither.NONE).save(out, optimize=True)


def reference_peaks(velocity: float = 4.0, aeration_pct: float = 0.0, probe: str = "P2") -> tuple[float, float]:
    """(experiment, seed SPH) peak in bar."""
    with open(REFERENCE) as fh:
        rows = csv.DictReader(line for line in fh if not line.startswith("#"))
        for row in rows:
            if (float(row["velocity_ms"]) == velocity and float(row["aeration_pct"]) == aeration_pct
                    and row["probe"] == probe):
                return float(row["experiment_bar"]), float(row["seed_sph_bar"])
    raise LookupError(f"{REFERENCE}: no row for V = {velocity}, aeration {aeration_pct} %, {probe}")


def p2_plot(run_path: Path, out: Path) -> None:
    run = read_run(run_path)
    t_ms, p_bar = run.time * MS_PER_S, run.probes["P2"] / PA_PER_BAR
    experiment, seed = reference_peaks()
    k = int(np.argmax(p_bar))
    top = 1.12 * max(experiment, seed, p_bar.max())
    fig = Figure(figsize=(9.0, 4.0))
    impact, whole = fig.subplots(1, 2, gridspec_kw=dict(width_ratios=(1, 1.6)))
    for ax in (impact, whole):
        ax.plot(t_ms, p_bar, color="C0", linewidth=1.0, label="taichi-sph, P2 (plate centre)")
        ax.axhline(experiment, color="k", linestyle="--", linewidth=1.0,
                   label=f"experiment peak (FROTH), {experiment:.2f} bar")
        ax.axhline(seed, color="C3", linestyle=":", linewidth=1.3, label=f"seed SPH peak, {seed:.2f} bar")
        ax.set_xlabel("time after contact (ms)")
        ax.grid(True, alpha=0.3)
    impact.plot(t_ms[k], p_bar[k], "o", color="C0", markersize=4)
    impact.annotate(f"{p_bar[k]:.1f} bar at {t_ms[k]:.2f} ms", (t_ms[k], p_bar[k]), xytext=(8, -4),
                    textcoords="offset points", fontsize="small")
    impact.set_xlim(0, IMPACT_WINDOW_MS)
    impact.set_ylabel("gauge pressure at P2 (bar)")
    impact.set_title("the impact", fontsize="medium")
    whole.set_xlim(0, t_ms[-1])
    whole.set_title("the whole run", fontsize="medium")
    fig.legend(*impact.get_legend_handles_labels(), loc="lower center", ncol=3, fontsize="small", frameon=False)
    # the impact's pressure wave back from the tank floor: 2 H / c0 after contact
    depth, c0 = float(run.scene_values["tank.water_depth"]), float(run.scene_values["fluid.c0"])
    echo = 2 * depth / c0 * MS_PER_S
    near = (t_ms > echo - 0.5) & (t_ms < echo + 1.0)
    whole.annotate(f"the wave back from the floor,\n2H/c0 = {echo:.1f} ms", (echo, p_bar[near].max()),
                   xytext=(echo + 3, 0.45 * top), fontsize="small", arrowprops=dict(arrowstyle="->", lw=0.8))
    for ax in (impact, whole):
        ax.set_ylim(min(-1.5, 1.1 * p_bar.min()), top)
    fig.suptitle("2D flat plate at V = 4 m/s on pure water (c0 = 350 m/s, dx = 0.01 m)", fontsize="medium")
    fig.tight_layout(rect=(0, 0.07, 1, 1))  # room for the legend under the panels
    fig.savefig(out, dpi=110)


def main(folder: str = "renders") -> None:
    folder = Path(folder)
    montage(folder, HERE / "impact.png")
    p2_plot(folder / "plate2d.h5", HERE / "p2_vs_experiment.png")
    for name in ("impact.png", "p2_vs_experiment.png"):
        print(f"{HERE / name}: {(HERE / name).stat().st_size / 1024:.0f} KB")


if __name__ == "__main__":
    main(*sys.argv[1:])
