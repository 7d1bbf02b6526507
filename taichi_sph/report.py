"""Reports over run files: peak pressure, its time, and the pressure impulses per probe."""

from __future__ import annotations

import numpy as np

from . import analysis


def probe_report(run_file, threshold_fraction: float = 0.1) -> list[dict]:
    """One row per probe: peak (Pa), its time (s), the seed's impulse 1/2 P_max (dt_rise + dt_fall)
    and the plain time integral of the main peak (Pa s); for plate scenes also the impact peak,
    the largest pressure before the tank floor's echo returns (analysis.impact_window)."""
    rows = []
    t = run_file.time
    for name, p in run_file.probes.items():
        row = dict(probe=name, samples=len(p), peak_pa=float("nan"), peak_time=float("nan"),
                   impulse_seed_pa_s=float("nan"), impulse_integral_pa_s=float("nan"))
        if len(p) >= 2 and np.max(p) > 0:
            imp = analysis.pressure_impulse(t, p, threshold_fraction=threshold_fraction)
            row.update(peak_pa=imp.peak.value, peak_time=imp.peak.time, impulse_seed_pa_s=imp.seed,
                       impulse_integral_pa_s=imp.integral, rise_time=imp.rise_time, fall_time=imp.fall_time)
        sv = run_file.scene_values
        if "plate.velocity" in sv and len(p) >= 2:
            window = analysis.impact_window(t, p, float(sv.get("fluid.rho0", 1000.0)), float(run_file.attrs["c0"]),
                                            float(sv["plate.velocity"]), float(sv["tank.water_depth"]))
            if window.sum() >= 2:
                i = int(np.flatnonzero(window)[np.argmax(p[window])])
                row.update(impact_peak_pa=float(p[i]), impact_peak_time=float(t[i]))
        rows.append(row)
    return rows
