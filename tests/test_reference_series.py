"""The seed's scheme does not drift: its probe series are deterministic on this machine and
match the stored series (cpu, float32) to within what a different CPU explains.

The stored series (tests/reference/*.npz) come from tests/reference/regenerate.py and change
only on purpose. Two checks, because Taichi compiles for the host CPU's features (its LLVM
backend picks the vector width and fused multiply-adds for the CPU it runs on), so the last
bits of a sum follow the CPU:

- **Bit for bit on one machine.** Two runs in one test give the same series to the bit: the cpu
  backend's sums are deterministic (the striped schedule adds each particle's terms in slot
  order on one thread), so any difference is a race, not rounding.
- **The stored series within a tolerance.** Each probe's largest difference from the stored
  series, over its largest stored value, must stay below TOLERANCE = 2e-6. Measured: the series
  were stored on an Intel Xeon (dev VM); on an AMD EPYC (family 26, 2-core KVM guest, commit
  7019555, 2026-12-21) every pressure row differs in its last bits, the largest difference is
  1.9e-7 of the peak (P1 1.6e-7, P2 1.9e-7, P3 1.6e-7; 2-3 float32 ulps; the time column
  identical) and it does not grow over the 555 steps. The tolerance is 10x that. A real change
  of the physics lies far outside it: raising the fluid's viscosity by 1 %
  (`--set fluid.viscosity=1.01e-3`, a term that hardly matters in an impact) moves the series by
  2.0-2.6e-5 of the peak, 10x the tolerance, and raising c0 by 0.1 % changes the number of steps.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

REFERENCE = Path(__file__).resolve().parent / "reference"
spec = importlib.util.spec_from_file_location("regenerate", REFERENCE / "regenerate.py")
regenerate = importlib.util.module_from_spec(spec)
spec.loader.exec_module(regenerate)

TOLERANCE = 2e-6  # of each column's largest stored value; measured across CPUs: 1.9e-7


def first_difference(key: str, got: np.ndarray, want: np.ndarray) -> str:
    differ = np.flatnonzero(got != want)
    if differ.size == 0:
        return ""
    i = differ[0]
    return f"{key}: {differ.size} of {len(want)} rows differ, first at row {i}: {got[i]!r} != {want[i]!r}"


@pytest.mark.quick
@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(regenerate.CASES))
def test_probe_series_deterministic_and_close_to_stored(name, tmp_path):
    stored = np.load(REFERENCE / f"{name}.npz")
    scene, overrides = regenerate.CASES[name]
    series = regenerate.run_case(scene, overrides, tmp_path / f"{name}.h5")
    again = regenerate.run_case(scene, overrides, tmp_path / f"{name}-again.h5")
    assert sorted(series) == sorted(again) == sorted(stored.files)
    for key in stored.files:  # (a) the same machine: bit for bit
        assert len(again[key]) == len(series[key]) and not first_difference(key, again[key], series[key]), \
            "two runs on one machine differ: " + first_difference(key, again[key], series[key])
    assert len(series["time"]) == len(stored["time"]), "a different number of steps"
    for key in stored.files:  # (b) the stored series: within the cross-CPU tolerance
        scale = np.abs(stored[key]).max()
        worst = np.abs(series[key] - stored[key]).max() / scale
        assert worst <= TOLERANCE, (f"{key} differs from the stored series by {worst:.3g} of its largest value "
                                    f"(tolerance {TOLERANCE:g}); " + first_difference(key, series[key], stored[key]))
    # the series is an impact, not a still tank: a stored reference of zeros would prove nothing
    assert stored["P2"].max() > 1e6
