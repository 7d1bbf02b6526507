#!/usr/bin/env bash
# The device check for a machine with an NVIDIA GPU (run once where one is lent):
# the backend-parametrised tests on cuda, the 3D benchmark (particle-steps/s and device
# memory per particle), then the seed's full 3D case (768,000 particles) at V = 4 m/s, pure
# water, through the splash (30 ms after contact, the shipped scene), with its five peaks, the
# splash at the seed's instants, the probe series and the plate's pressure map. Numbers go
# to $OUT. Sets up the venv only where none is present (the device machine may be offline:
# then build the venv here and carry it).
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/gpu_check}
mkdir -p "$OUT"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu.txt"
[ -x .venv/bin/taichi-sph ] || bash .ci/setup
.venv/bin/python -m pytest -q -k "cuda" tests/test_grid.py tests/test_kernel.py tests/test_neighbour_lists.py 2>&1 \
    | tail -n 5 | tee "$OUT/tests.txt"
.venv/bin/taichi-sph bench --arch cuda --case plate3d --steps 100 --json | tee "$OUT/bench3d.json"
.venv/bin/taichi-sph bench --arch cuda --case plate2d --steps 500 --json | tee "$OUT/bench2d.json"
time .venv/bin/taichi-sph run scenes/plate3d.toml --arch cuda --out "$OUT/plate3d.h5" --force --quiet | tee "$OUT/plate3d.txt"
.venv/bin/taichi-sph report "$OUT/plate3d.h5" --plate-map "$OUT/plate3d_map.png" --probes-plot "$OUT/plate3d_probes.png" \
    --times 0,0.0096,0.028 | tee -a "$OUT/plate3d.txt"
.venv/bin/taichi-sph report "$OUT/plate3d.h5" --json --times 0,0.0096,0.028 > "$OUT/plate3d_report.json"
# the map over time as a GGUI movie (needs the machine's Vulkan driver; a failure here loses nothing above)
.venv/bin/taichi-sph render "$OUT/plate3d.h5" --plate-map --arch cuda --out "$OUT/plate3d_map.mp4" 2>&1 \
    | tail -n 3 | tee -a "$OUT/plate3d.txt"
# the seed's top views (Figs 22-24), framed on the plate, coloured by height above the still surface
.venv/bin/taichi-sph render "$OUT/plate3d.h5" --mode particles --camera plate --colour height \
    --stills 0,0.0096,0.028 --arch cuda --out "$OUT/plate3d_top.mp4" 2>&1 | tail -n 4 | tee -a "$OUT/plate3d.txt"
