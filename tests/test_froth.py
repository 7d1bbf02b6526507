"""The plate's P2 peak against the FROTH drop tests (Ma et al. 2016), pure water, at the coarse
dx CI affords.

The peak at the plate centre comes in the acoustic phase of the first half millisecond, before
the relief from the plate's edges arrives (half the width over c0, 0.36 ms), so it hardly
depends on dx: at dx = 0.02 it is the dx = 0.01 matrix's within 0.2 % (README, "Results at a
glance"). Measured (2026-12-21, AMD EPYC, cpu f32, the solver of commit 7019555, the accurate
preset's row with its one-sweep scheme of commit fb958f0, the two-sweep scheme's 14.47 bar and
26.16 bar before; plate2d with
`--set resolution.dx=0.02 --set time.end=0.002 --set numerics.preset=P --set plate.velocity=V`),
P2's peak over the experiment's (16.98 and 28.47 bar, taichi_sph/analysis/reference/
plate_peak_pressures.csv):

| preset | V = 4 m/s | V = 7 m/s |
|---|---|---|
| seed | 19.76 bar, 1.164 | 35.85 bar, 1.259 |
| accurate | 14.60 bar, 0.860 | 26.73 bar, 0.939 |

Each ratio must stay within 0.03 of its measured value (3 % of the peak, where a CPU's rounding
moves it by 1e-7 and halving dx by 0.2 %), and within 30 % of the experiment.
"""

import numpy as np
import pytest
from conftest import SCENES
from test_physics import run_probes

from taichi_sph.analysis.reference_tables import load_reference
from taichi_sph.config import scene
from taichi_sph.sph.solver import Simulation

MEASURED = {("seed", 4.0): 1.164, ("seed", 7.0): 1.259, ("accurate", 4.0): 0.860, ("accurate", 7.0): 0.939}
ABOUT_MEASURED = 0.03  # of the ratio
ABOUT_EXPERIMENT = 0.30


@pytest.mark.slow
@pytest.mark.parametrize("preset,velocity", [pytest.param(*case, marks=pytest.mark.quick) if case == ("seed", 4.0)
                                             else case for case in sorted(MEASURED)])
def test_p2_peak_against_the_froth_experiment(cpu, preset, velocity):
    s = scene.load(SCENES / "plate2d.toml", ["resolution.dx=0.02", "time.end=0.002", f"numerics.preset={preset}",
                                             f"plate.velocity={velocity}"])
    t, p = run_probes(Simulation(s), s.time.end)
    p2 = p[:, [probe.name for probe in s.probes].index("P2")]
    experiment = load_reference().peak(0.0, velocity, "P2").experiment_bar
    assert experiment == {4.0: 16.98, 7.0: 28.47}[velocity]
    i = int(np.argmax(p2))
    ratio = p2[i] / 1e5 / experiment
    assert t[i] < 0.5e-3, "the peak is the acoustic phase's"
    assert ratio == pytest.approx(MEASURED[preset, velocity], abs=ABOUT_MEASURED), f"P2 {p2[i] / 1e5:.2f} bar"
    assert abs(ratio - 1.0) < ABOUT_EXPERIMENT
