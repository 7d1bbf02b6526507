"""Post-processing of probe pressure time series (pure numpy, no Taichi).

A probe series is a pair ``t`` (s, 1-D, strictly increasing) and ``p`` (Pa gauge, same
length). Between samples the series is taken to be piecewise linear, so every interval end
that falls between samples (pulse bounds, contact time, acoustic window) is found by linear
interpolation and every time integral is the exact integral of that interpolant (the
trapezoidal rule, end segments included).

What is measured (docs/physics.md §11 Probes and impulses, §12 Analytic anchors):

- the main peak and its pulse bounds, and the pressure impulse both as the seed paper
  defines it, I = 1/2 P_max (dt_rise + dt_fall), and as the plain time integral of the peak;
- the time of the first large peak, which the seed uses as t = 0 of its time axes;
- the peak of the series' running mean over a window: what a sensor that averages over that
  time would read, and the measure of an impact that no longer depends on the scheme's
  artificial sound speed (docs/dambreak.md);
- the acoustic phase of a flat impact: from contact until relief arrives from the plate
  edges, (L/2)/c0 later, the pressure should sit near rho0 c0 V (1 + 2 V/c0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "Peak",
    "Impulse",
    "AcousticCheck",
    "find_peak",
    "running_mean",
    "windowed_peak",
    "pulse_bounds",
    "pressure_impulse",
    "first_peak_time",
    "contact_time",
    "acoustic_theory",
    "acoustic_check",
    "relative_error",
]


@dataclass(frozen=True)
class Peak:
    """The global maximum of a series: sample index, its time (s) and value (Pa)."""

    index: int
    time: float
    value: float


@dataclass(frozen=True)
class Impulse:
    """The main pressure pulse.

    ``t_start``/``t_end`` are the pulse bounds (s), ``rise_time = peak.time - t_start``,
    ``fall_time = t_end - peak.time``, ``seed = 0.5 * peak.value * (rise_time + fall_time)``
    (Pa s, the seed paper's impulse) and ``integral`` the time integral of p over
    [t_start, t_end] (Pa s).
    """

    peak: Peak
    t_start: float
    t_end: float
    rise_time: float
    fall_time: float
    seed: float
    integral: float


@dataclass(frozen=True)
class AcousticCheck:
    """The acoustic phase of an impact compared with the first-order theory.

    The window is [t_contact, t_relief] (s); ``mean`` is the time-average of p over it
    (Pa), ``theory`` the acoustic pressure (Pa), ``ratio = mean / theory``, ``peak`` the
    largest sample inside the window (Pa) and ``overshoot = peak / mean``.
    """

    t_contact: float
    t_relief: float
    mean: float
    theory: float
    ratio: float
    peak: float
    overshoot: float


# --------------------------------------------------------------------------- validation


def _series(t: ArrayLike, p: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return t, p as float arrays after checking they form a valid probe series."""
    t = np.asarray(t, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    if t.ndim != 1 or p.ndim != 1:
        raise ValueError(f"t and p must be 1-D arrays, got shapes {t.shape} and {p.shape}")
    if t.size != p.size:
        raise ValueError(f"t and p must have the same length, got {t.size} and {p.size}")
    if t.size < 2:
        raise ValueError(f"a series needs at least 2 samples, got {t.size}")
    if not np.all(np.isfinite(t)):
        raise ValueError("t contains non-finite values (nan or inf)")
    if not np.all(np.isfinite(p)):
        raise ValueError("p contains non-finite values (nan or inf)")
    if not np.all(np.diff(t) > 0):
        raise ValueError("t must be strictly increasing")
    return t, p


def _finite(name: str, value: float, positive: bool = False) -> float:
    """Return value as float after checking it is finite (and > 0 if positive)."""
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if positive and value <= 0:
        raise ValueError(f"{name} must be > 0, got {value}")
    return value


def _fraction(name: str, value: float, low_open: bool, high_open: bool) -> float:
    """Return value as float after checking it lies in the interval between 0 and 1."""
    value = _finite(name, value)
    if (value < 0 or (low_open and value == 0)) or (value > 1 or (high_open and value == 1)):
        lo, hi = "(" if low_open else "[", ")" if high_open else "]"
        raise ValueError(f"{name} must lie in {lo}0, 1{hi}, got {value}")
    return value


def _integrate(t: NDArray[np.float64], p: NDArray[np.float64], a: float, b: float) -> float:
    """Integral over [a, b] (inside [t[0], t[-1]]) of the piecewise-linear interpolant of p."""
    inside = (t > a) & (t < b)
    ts = np.concatenate(([a], t[inside], [b]))
    ps = np.interp(ts, t, p)
    return float(np.sum(0.5 * (ps[1:] + ps[:-1]) * np.diff(ts)))


# --------------------------------------------------------------------------- peaks and pulses


def find_peak(t: ArrayLike, p: ArrayLike) -> Peak:
    """Global maximum of p: index i = argmax p (the first one on ties), t[i] and p[i]."""
    t, p = _series(t, p)
    i = int(np.argmax(p))
    return Peak(index=i, time=float(t[i]), value=float(p[i]))


def _cumulative(t: NDArray[np.float64], p: NDArray[np.float64], s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Integral of the piecewise-linear interpolant of p from t[0] to each time s (in [t[0], t[-1]])."""
    at_samples = np.concatenate(([0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(t))))
    k = np.clip(np.searchsorted(t, s, side="right") - 1, 0, len(t) - 2)
    p_s = np.interp(s, t, p)
    return at_samples[k] + 0.5 * (p[k] + p_s) * (s - t[k])


def running_mean(t: ArrayLike, p: ArrayLike, window: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The mean of p over [t_i - window/2, t_i + window/2], at each sample time t_i whose
    window lies inside the series: (times, means), both empty when the series is shorter than
    the window. The mean is the exact one of the piecewise-linear interpolant; window = 0
    returns the series itself."""
    t, p = _series(t, p)
    window = _finite("window", window)
    if window < 0:
        raise ValueError(f"window must be >= 0 s, got {window!r}")
    if window == 0:
        return t, p
    half = 0.5 * window
    centres = t[(t - half >= t[0]) & (t + half <= t[-1])]
    if len(centres) == 0:
        return centres, np.zeros(0)
    means = (_cumulative(t, p, centres + half) - _cumulative(t, p, centres - half)) / window
    return centres, means


def windowed_peak(t: ArrayLike, p: ArrayLike, window: float) -> Peak | None:
    """The largest running mean of p over `window` (running_mean), with the centre time of its
    window and that sample's index in t; None when the series is shorter than the window."""
    t, p = _series(t, p)
    centres, means = running_mean(t, p, window)
    if len(means) == 0:
        return None
    j = int(np.argmax(means))
    return Peak(index=int(np.searchsorted(t, centres[j])), time=float(centres[j]), value=float(means[j]))


def pulse_bounds(
    t: ArrayLike, p: ArrayLike, peak_index: int, threshold_fraction: float = 0.1
) -> tuple[float, float]:
    """Ends (t_start, t_end) of the pulse around sample ``peak_index``.

    The pulse is the contiguous run of samples around the peak with
    p > threshold = threshold_fraction * p[peak_index]. Each end is the time at which the
    line between the two samples straddling the threshold (one > threshold, one <= it)
    crosses it; where p never drops to the threshold on one side, that end is t[0] (left)
    or t[-1] (right). Requires p[peak_index] > 0 and 0 <= threshold_fraction < 1.
    """
    t, p = _series(t, p)
    k = int(peak_index)
    if k != peak_index or not 0 <= k < p.size:
        raise ValueError(f"peak_index must be an integer in [0, {p.size - 1}], got {peak_index}")
    if p[k] <= 0:
        raise ValueError(f"the peak value must be > 0 Pa to define a pulse, got {p[k]}")
    thr = _fraction("threshold_fraction", threshold_fraction, low_open=False, high_open=True) * p[k]

    below_left = np.flatnonzero(p[:k] <= thr)
    if below_left.size:
        i = int(below_left[-1])  # p[i] <= thr < p[i + 1]
        t_start = t[i] + (thr - p[i]) * (t[i + 1] - t[i]) / (p[i + 1] - p[i])
    else:
        t_start = t[0]

    below_right = np.flatnonzero(p[k + 1 :] <= thr)
    if below_right.size:
        j = k + 1 + int(below_right[0])  # p[j - 1] > thr >= p[j]
        t_end = t[j - 1] + (p[j - 1] - thr) * (t[j] - t[j - 1]) / (p[j - 1] - p[j])
    else:
        t_end = t[-1]
    return float(t_start), float(t_end)


def pressure_impulse(t: ArrayLike, p: ArrayLike, threshold_fraction: float = 0.1) -> Impulse:
    """Impulse of the main (global-maximum) pulse.

    With [t_start, t_end] = pulse_bounds(t, p, argmax p, threshold_fraction),
    rise_time = t_peak - t_start, fall_time = t_end - t_peak,
    seed = 0.5 * P_max * (rise_time + fall_time) (the seed paper's definition) and
    integral = trapezoidal integral of p over [t_start, t_end], the interpolated end
    segments included.
    """
    t, p = _series(t, p)
    peak = find_peak(t, p)
    t_start, t_end = pulse_bounds(t, p, peak.index, threshold_fraction)
    rise, fall = peak.time - t_start, t_end - peak.time
    return Impulse(
        peak=peak,
        t_start=t_start,
        t_end=t_end,
        rise_time=rise,
        fall_time=fall,
        seed=0.5 * peak.value * (rise + fall),
        integral=_integrate(t, p, t_start, t_end),
    )


def first_peak_time(t: ArrayLike, p: ArrayLike, fraction: float = 0.5) -> float:
    """Time of the first local maximum of p whose value is >= fraction * max(p).

    A local maximum is a sample i with p[i-1] <= p[i] > p[i+1] where a plateau (a run of
    equal samples) rising before and falling after counts once, at its first sample. The
    first and last samples (or plateaus touching them) count only if they hold the global
    maximum. The seed shifts its time axes so that this time, for probe P1, is t = 0.
    Requires max(p) > 0 and 0 < fraction <= 1.
    """
    t, p = _series(t, p)
    frac = _fraction("fraction", fraction, low_open=True, high_open=False)
    p_max = float(np.max(p))
    if p_max <= 0:
        raise ValueError(f"the global maximum must be > 0 Pa, got {p_max}")
    # Collapse plateaus: runs of equal values, each kept at its first sample.
    starts = np.flatnonzero(np.concatenate(([True], p[1:] != p[:-1])))
    v = p[starts]
    n = v.size
    for r in range(n):
        rises = r == 0 or v[r - 1] < v[r]
        falls = r == n - 1 or v[r + 1] < v[r]
        at_end = r == 0 or r == n - 1
        if rises and falls and (not at_end or v[r] == p_max) and v[r] >= frac * p_max:
            return float(t[starts[r]])
    raise AssertionError("unreachable: the global maximum is always a local maximum")


def contact_time(t: ArrayLike, p: ArrayLike, level: float) -> float:
    """First time at which p reaches ``level`` (Pa): t[0] if p[0] >= level, otherwise the
    linear interpolation between the last sample below the level and the first one at or
    above it. ValueError if p never reaches the level."""
    t, p = _series(t, p)
    level = _finite("level", level)
    reached = np.flatnonzero(p >= level)
    if reached.size == 0:
        raise ValueError(f"p never reaches the level {level:g} Pa (max p = {np.max(p):g} Pa)")
    j = int(reached[0])
    if j == 0:
        return float(t[0])
    return float(t[j - 1] + (level - p[j - 1]) * (t[j] - t[j - 1]) / (p[j] - p[j - 1]))


# --------------------------------------------------------------------------- acoustic phase


def acoustic_theory(rho0: float, c0: float, v: float) -> float:
    """First-order acoustic (piston / flat-impact) pressure for Tait gamma = 7:
    rho0 * c0 * v * (1 + 2 v / c0), in Pa for rho0 in kg/m^3, c0 and v in m/s."""
    rho0 = _finite("rho0", rho0, positive=True)
    c0 = _finite("c0", c0, positive=True)
    v = _finite("v", v)
    return rho0 * c0 * v * (1.0 + 2.0 * v / c0)


def acoustic_check(
    t: ArrayLike,
    p: ArrayLike,
    rho0: float,
    c0: float,
    v: float,
    half_width: float,
    contact_fraction: float = 0.05,
) -> AcousticCheck:
    """Compare the acoustic phase of an impact with acoustic_theory(rho0, c0, v).

    theory = acoustic_theory(rho0, c0, v); t_contact = contact_time(t, p,
    contact_fraction * theory); t_relief = t_contact + half_width / c0 (relief from the
    plate edges arrives); mean = (integral of p over [t_contact, t_relief], trapezoidal
    with interpolated ends) / (t_relief - t_contact); ratio = mean / theory;
    peak = max of the samples with t_contact <= t <= t_relief; overshoot = peak / mean.
    ValueError if the window runs past the end of the series, holds fewer than 3 samples
    or has a mean <= 0.
    """
    t, p = _series(t, p)
    theory = acoustic_theory(rho0, c0, v)
    if theory <= 0:
        raise ValueError(f"the acoustic pressure must be > 0 (v > 0), got {theory:g} Pa")
    half_width = _finite("half_width", half_width, positive=True)
    frac = _fraction("contact_fraction", contact_fraction, low_open=True, high_open=False)
    t_contact = contact_time(t, p, frac * theory)
    t_relief = t_contact + half_width / c0
    if t_relief > t[-1]:
        raise ValueError(
            f"the acoustic window [{t_contact:g}, {t_relief:g}] s runs past the end of the "
            f"series at {t[-1]:g} s"
        )
    inside = (t >= t_contact) & (t <= t_relief)
    if np.count_nonzero(inside) < 3:
        raise ValueError(
            f"the acoustic window [{t_contact:g}, {t_relief:g}] s holds "
            f"{np.count_nonzero(inside)} samples (at least 3 needed): the series is sampled "
            f"too coarsely"
        )
    mean = _integrate(t, p, t_contact, t_relief) / (t_relief - t_contact)
    if mean <= 0:
        raise ValueError(f"the mean pressure over the acoustic window is {mean:g} Pa (<= 0)")
    peak = float(np.max(p[inside]))
    return AcousticCheck(
        t_contact=t_contact,
        t_relief=t_relief,
        mean=mean,
        theory=theory,
        ratio=mean / theory,
        peak=peak,
        overshoot=peak / mean,
    )


def mean_abs_log(ratios) -> float:
    """Mean |ln r| over the ratios that are not None (a model against the experiment: 0 is exact,
    ln 2 a factor of two either way); ValueError when none is given."""
    logs = [abs(np.log(r)) for r in ratios if r is not None]
    if not logs:
        raise ValueError("no case with an experiment")
    return float(np.mean(logs))


def relative_error(value: float, reference: float) -> float:
    """Relative error (value - reference) / reference; ValueError if reference == 0."""
    value = _finite("value", value)
    reference = _finite("reference", reference)
    if reference == 0:
        raise ValueError("relative_error: reference is 0, the relative error is undefined")
    return (value - reference) / reference


def impact_window(t: np.ndarray, p: np.ndarray, rho0: float, c0: float, v: float, depth: float,
                  contact_fraction: float = 0.05) -> np.ndarray:
    """Boolean mask of the impact: from first contact until the floor's echo can return.

    Contact is where p first reaches contact_fraction * acoustic_theory(rho0, c0, v) (the mask
    keeps one sample before it); the
    compression wave then needs 2 depth / c0 to reach the tank floor and come back. Later
    events (echoes, the water leaving the plate at cavitation and hitting it again) belong
    to the tank, not to the impact that the seed's tables report. An empty mask when the
    probe never sees contact.
    """
    t, p = _series(t, p)
    level = contact_fraction * acoustic_theory(rho0, c0, v)
    try:
        start = contact_time(t, p, level)
    except ValueError:
        return np.zeros(len(t), dtype=bool)
    mask = (t >= start) & (t <= start + 2.0 * depth / c0)
    first = int(np.argmax(mask))
    mask[max(first - 1, 0)] = True  # one sample before contact, so crossings can be interpolated
    return mask
