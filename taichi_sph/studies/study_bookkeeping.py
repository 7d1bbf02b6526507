"""The study's bookkeeping, pure functions of numbers: from run rows to the table of errors.

spread (each value against the finest dx's), richardson (the extrapolation from the three
finest resolutions, an Extrapolation), measure_rows (a row per run and measure with its
reference, discretisation error, model error and spread), extrapolations (the fit per curve of
an EXTRAPOLATED measure), dominated and dominance (which preset's points are cheaper and more
accurate), and timed_wall (a run's wall time without kernel compilation). study.py re-exports
these names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from taichi_sph.analysis import series
from taichi_sph.studies.study_cases import EXTRAPOLATED, MEASURES, PEAK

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
    """The curve a measure row belongs to: (case, preset, measure, h/dx, c0)."""
    return row["case"], row["preset"], row["measure"], float(row["h_over_dx"]), float(row["c0"])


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
                             h_over_dx=run["h_over_dx"], c0=run["c0"], particles=run["particles"],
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
                             first_preset[r["preset"]], float(r["h_over_dx"]), float(r["c0"]), -float(r["dx"])))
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
        out.append(dict(case=key[0], preset=key[1], measure=key[2], h_over_dx=key[3], c0=key[4], dxs=dxs,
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
    """Per (case, measure, h/dx, c0) where both presets ran: how many of `worse`'s points
    `better` dominates (dominated) and the other way round, over the discretisation errors."""
    points: dict[tuple, dict[str, list[tuple[float, float]]]] = {}
    for r in rows:
        case, preset, m, h, c0 = curve_key(r)
        points.setdefault((case, m, h, c0), {}).setdefault(preset, []).append((r["wall_s"], abs(r["error"])))
    out = []
    for (case, m, h, c0), by_preset in points.items():
        if better in by_preset and worse in by_preset:
            b, w = by_preset[better], by_preset[worse]
            out.append(dict(case=case, measure=m, h_over_dx=h, c0=c0, better=better, worse=worse,
                            dominated=dominated(b, w), of=len(w), back=dominated(w, b), of_back=len(b)))
    return out


def timed_wall(durations: list[float], kinds: list) -> tuple[float, float]:
    """Wall time of a run without kernel compilation, and the compilation time.

    The step compiles on its first use of each variant (kinds[i]: which variant step i was,
    e.g. with or without the Shepard filter). Each such first step is replaced by the median
    of the other steps of its kind (of all other steps where it is the only one of its kind;
    left out where it is the only step). compile_s is what the replacement removed."""
    if len(durations) != len(kinds):
        raise ValueError(f"durations and kinds differ in length ({len(durations)} and {len(kinds)})")
    first: dict = {}
    for i, k in enumerate(kinds):
        first.setdefault(k, i)
    compiled = set(first.values())
    rest = [d for i, d in enumerate(durations) if i not in compiled]
    wall, compile_s = float(sum(rest)), 0.0
    for k, i in first.items():
        same = [d for j, d in enumerate(durations) if kinds[j] == k and j not in compiled]
        pool = same or rest
        stand_in = float(np.median(pool)) if pool else 0.0
        wall += stand_in
        compile_s += durations[i] - stand_in
    return wall, compile_s
