"""Regenerate the stored reference probe series, on purpose only.

    .venv/bin/python tests/reference/regenerate.py

runs each case of CASES on the cpu backend in float32 and stores its probe series (time and
every probe, as the run file holds them) in tests/reference/<name>.npz. test_reference_series
checks that two runs of the current code agree bit for bit and reproduce the stored series
within the measured cross-CPU tolerance (its docstring). Regenerate only when a change is
meant to alter the numbers of the seed's scheme, and say so in the commit.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np

HERE = Path(__file__).resolve().parent

# name -> (scene, overrides): coarse, short runs of the seed's scheme
CASES = {
    "plate2d_dx0.02_4ms": ("plate2d", ["resolution.dx=0.02", "time.end=0.004"]),
}


def run_case(scene: str, overrides: list[str], out: Path) -> dict[str, np.ndarray]:
    """Run `scene` through the command line into `out`; its probe series as arrays."""
    from taichi_sph import cli

    args = ["run", scene, "--arch", "cpu", "--fp", "32", "--out", str(out), "--force", "--quiet",
            "--keep-awake", "off"]
    for item in overrides:
        args += ["--set", item]
    cli.main(args)
    with h5py.File(out, "r") as f:
        return {name: f["probes"][name][:] for name in f["probes"]}


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        for name, (scene, overrides) in CASES.items():
            series = run_case(scene, overrides, Path(tmp) / f"{name}.h5")
            np.savez_compressed(HERE / f"{name}.npz", **series)
            print(f"{name}: {len(series['time'])} rows of {sorted(series)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
