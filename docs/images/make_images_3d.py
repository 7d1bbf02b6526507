"""The 3D pictures of docs/3d.md (and the README's), from a plate3d run through the splash:

    .venv/bin/taichi-sph run plate3d --out renders/plate3d.h5 --force
    .venv/bin/python docs/images/make_images_3d.py [renders/plate3d.h5 [OUT_DIR]]

It renders the stored frames with the package's own renderer (taichi-sph render), then lays
the stills out in rows:

plate3d_top.png: the plate and one plate width of water around it, seen from above, at the
seed's three instants (contact, 9.6 ms and 28 ms after it; its Figs 22-24), coloured by the
height above the still surface (0-5 cm);
plate3d_slice.png: the pressure in the vertical plane through the plate centre at the same
instants, each on its own colour range, as the 2D frames;
plate3d_probes.png: the five probes' pressure against time (the seed's Figs 26-27);
plate3d_map.png: the bottom face's pressure map at its peak and each point's peak (Fig 25).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from PIL import Image

HERE = Path(__file__).resolve().parent
TIMES = (0.0, 0.0096, 0.028)
SIZE = "960x720"
SCALE = 0.5  # each still's share of its size in a row


def taichi_sph(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "taichi_sph", *args], check=True)


def row(stills: list[Path], out: Path) -> None:
    tiles = [Image.open(p).convert("RGB") for p in stills]
    w, h = (round(SCALE * v) for v in tiles[0].size)
    sheet = Image.new("RGB", (len(tiles) * w, h), "white")
    for k, tile in enumerate(tiles):
        sheet.paste(tile.resize((w, h), Image.LANCZOS), (k * w, 0))
    sheet.quantize(colors=256, dither=Image.Dither.NONE).save(out, optimize=True)


def main(run: str = "renders/plate3d.h5", out_dir: str | None = None) -> None:
    run_path = Path(run)
    out = Path(out_dir) if out_dir else HERE
    work = run_path.parent
    stills = ",".join(f"{t:g}" for t in TIMES)
    views = {"top": ["--mode", "particles", "--camera", "plate", "--colour", "height"],
             "slice": ["--mode", "contour"]}
    for name, options in views.items():
        movie = work / f"{run_path.stem}_{name}.mp4"
        taichi_sph("render", str(run_path), *options, "--stills", stills, "--size", SIZE, "--out", str(movie))
        row([work / f"{movie.stem}_t{t:.4f}.png" for t in TIMES], out / f"plate3d_{name}.png")
    taichi_sph("report", str(run_path), "--plate-map", str(out / "plate3d_map.png"),
               "--probes-plot", str(out / "plate3d_probes.png"))
    for name in ("top", "slice", "probes", "map"):
        path = out / f"plate3d_{name}.png"
        print(f"{path}: {path.stat().st_size / 1024:.0f} KB")


if __name__ == "__main__":
    main(*sys.argv[1:])
