"""Tests of taichi_sph.analysis.series on synthetic series whose answers are worked out by hand."""

import numpy as np
import pytest

from taichi_sph.analysis import series

P = 2.0e5  # Pa


def triangle(n_per_ms: int = 1):
    """0 until 20 ms, linear rise to P at 30 ms (T1 = 10 ms), linear fall to 0 at 60 ms
    (T2 = 30 ms), 0 until 100 ms; knees on samples, built from integers so it is exact."""
    i = np.arange(100 * n_per_ms + 1)
    ms = i / n_per_ms
    p = np.clip(np.where(ms <= 30, P * (ms - 20) / 10, P * (60 - ms) / 30), 0, None)
    return ms * 1e-3, p


# --------------------------------------------------------------------------- peaks and pulses


def test_find_peak_triangle_and_ties():
    t, p = triangle()
    peak = series.find_peak(t, p)
    assert (peak.index, peak.time, peak.value) == (30, 0.030, P)
    assert series.find_peak([0, 1, 2, 3], [0, 3, 1, 3]).index == 1  # first on ties


@pytest.mark.quick
def test_triangle_bounds_and_impulse():
    t, p = triangle()
    f = 0.1
    # Rise P (t - 20 ms)/T1 crosses f P at 20 + f T1 = 21 ms; fall crosses at 30 + (1 - f) T2 = 57 ms.
    assert series.pulse_bounds(t, p, 30, f) == pytest.approx((0.021, 0.057), rel=1e-12)
    imp = series.pressure_impulse(t, p, f)
    assert imp.rise_time == pytest.approx(0.009, rel=1e-9)  # (1 - f) T1
    assert imp.fall_time == pytest.approx(0.027, rel=1e-9)  # (1 - f) T2
    # seed = 0.5 P (1 - f)(T1 + T2) = 0.5 * 2e5 * 0.9 * 0.04 = 3600 Pa s
    assert imp.seed == pytest.approx(3600.0, rel=1e-9)
    # integral = triangle area 0.5 P (T1 + T2) = 4000 less two tails 0.5 P f^2 T: 4000 (1 - f^2)
    assert imp.integral == pytest.approx(3960.0, rel=1e-9)


def test_pulse_bounds_other_threshold_and_open_ends():
    t, p = triangle()
    # f = 0.5: 20 + 5 = 25 ms and 30 + 15 = 45 ms.
    assert series.pulse_bounds(t, p, 30, 0.5) == pytest.approx((0.025, 0.045), rel=1e-12)
    # Falls from the first sample: left end is t[0]; 8 -> 4 crosses 5 at 1 + 3/4.
    assert series.pulse_bounds([0, 1, 2, 3], [10, 8, 4, 0], 0, 0.5) == (0.0, 1.75)
    # 2 -> 8 crosses 5 at 0.5; still above the threshold at the last sample: right end t[-1].
    assert series.pulse_bounds([0, 1, 2, 3], [2, 8, 10, 9], 2, 0.5) == (0.5, 3.0)


def test_noisy_triangle():
    t, p = triangle(n_per_ms=10)  # dt = 0.1 ms
    rng = np.random.default_rng(12345)
    noisy = p + rng.normal(0.0, 0.005 * P, p.size)  # 0.5 % of the peak
    dt = t[1] - t[0]
    assert abs(series.find_peak(t, noisy).time - 0.030) <= dt * (1 + 1e-9)
    imp = series.pressure_impulse(t, noisy, 0.1)
    assert imp.seed == pytest.approx(3600.0, rel=0.02)
    assert imp.integral == pytest.approx(3960.0, rel=0.01)


def test_first_peak_time():
    t = np.linspace(0.0, 0.06, 61)  # 1 ms
    knots_t = [0.0, 0.010, 0.020, 0.030, 0.040, 0.050, 0.060]
    knots_p = [0.0, 0.3, 0.0, 0.8, 0.1, 1.0, 0.0]  # bump, first big peak, global max
    p = P * np.interp(t, knots_t, knots_p)
    assert series.first_peak_time(t, p, 0.5) == pytest.approx(0.030)
    assert series.first_peak_time(t, p, 0.2) == pytest.approx(0.010)
    assert series.first_peak_time(t, p, 0.9) == pytest.approx(0.050)
    # A plateau counts at its first sample; the last sample counts when it is the global max.
    assert series.first_peak_time([0, 1, 2, 3, 4], [0, 5, 5, 5, 0]) == 1.0
    assert series.first_peak_time([0, 1, 2, 3], [0, 1, 2, 3]) == 3.0
    assert series.first_peak_time([0, 1, 2, 3], [3, 1, 0, 2]) == 0.0


def test_contact_time_interpolates():
    t, p = [0.0, 1.0, 2.0], [0.0, 100.0, 300.0]
    assert series.contact_time(t, p, 200.0) == 1.5
    assert series.contact_time(t, p, 100.0) == 1.0
    assert series.contact_time(t, p, -5.0) == 0.0
    with pytest.raises(ValueError, match="500"):
        series.contact_time(t, p, 500.0)


# --------------------------------------------------------------------------- acoustic phase

RHO0, C0, V, HALF = 1000.0, 350.0, 5.0, 0.125
THEORY = 1.8e6  # rho0 c0 V + 2 rho0 V^2 = 1.75e6 + 5e4 Pa
DURATION = HALF / C0  # 0.125 / 350 s


def plateau(dt=1e-5):
    """0 Pa, then a step (over 1e-12 s) at t = 50 dt to exactly the theory value."""
    t = np.arange(201) * dt
    p = np.where(np.arange(201) >= 50, THEORY, 0.0)
    t[49] = t[50] - 1e-12
    return t, p


def test_acoustic_theory():
    assert series.acoustic_theory(RHO0, C0, V) == pytest.approx(THEORY, rel=1e-12)


@pytest.mark.quick
def test_acoustic_plateau_matches_theory():
    t, p = plateau()
    chk = series.acoustic_check(t, p, RHO0, C0, V, HALF)
    assert chk.t_contact == pytest.approx(5e-4, abs=1e-11)
    assert chk.t_relief == pytest.approx(chk.t_contact + DURATION, rel=1e-12)
    assert chk.theory == pytest.approx(THEORY, rel=1e-12)
    assert chk.ratio == pytest.approx(1.0, abs=1e-6)
    assert chk.overshoot == pytest.approx(1.0, abs=1e-6)


def test_acoustic_spike_overshoot():
    dt = 1e-5
    t, p = plateau(dt)
    p[60] = 1.5 * THEORY  # one sample inside the window
    chk = series.acoustic_check(t, p, RHO0, C0, V, HALF)
    # The spike adds a triangle of height 0.5 THEORY and base 2 dt: mean = THEORY (1 + 0.5 dt/D),
    # dt/D = 1e-5 * 350 / 0.125 = 0.028, so mean = 1.014 THEORY and overshoot = 1.5 / 1.014.
    assert chk.peak == 1.5 * THEORY
    assert chk.mean == pytest.approx(1.014 * THEORY, rel=1e-6)
    assert chk.overshoot == pytest.approx(1.5 / 1.014, rel=1e-6)


def test_acoustic_window_errors():
    t = np.arange(201) * 2e-4  # window of 0.36 ms holds one sample
    p = np.where(np.arange(201) >= 50, THEORY, 0.0)
    with pytest.raises(ValueError, match="too coarsely"):
        series.acoustic_check(t, p, RHO0, C0, V, HALF)
    t, p = plateau()
    with pytest.raises(ValueError, match="past the end"):
        series.acoustic_check(t[:70], p[:70], RHO0, C0, V, HALF)
    with pytest.raises(ValueError, match="level"):
        series.acoustic_check(t, 0.01 * p, RHO0, C0, V, HALF)


def test_relative_error():
    assert series.relative_error(110.0, 100.0) == pytest.approx(0.1)
    assert series.relative_error(-90.0, -100.0) == pytest.approx(-0.1)
    with pytest.raises(ValueError, match="reference is 0"):
        series.relative_error(1.0, 0.0)


def test_running_mean_of_a_pulse_is_its_impulse_over_the_window():
    # a rectangular pulse of height A and duration d, sampled unevenly: the mean over a window
    # w >= d that covers it is A d / w; over w <= d inside it, A. The interpolant's ramps at the
    # pulse's ends are one sample long, so the impulse is A (d + one sample step).
    rng = np.random.default_rng(3)
    t = np.sort(np.concatenate(([0.0, 1.0], rng.uniform(0.0, 1.0, 4000))))
    A, start, end = 7.0, 0.40, 0.45
    p = np.where((t >= start) & (t <= end), A, 0.0)
    impulse = float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))  # the trapezoidal rule
    for w in (0.1, 0.2):
        peak = series.windowed_peak(t, p, w)
        assert peak.value == pytest.approx(impulse / w, rel=1e-9)
        assert peak.time - w / 2 <= start and peak.time + w / 2 >= end
    assert series.windowed_peak(t, p, 0.02).value == pytest.approx(A, rel=1e-12)
    # a sine's mean over a window w centred on its crest: sin(pi w / T) / (pi w / T) of it
    t = np.linspace(0.0, 2.0, 20001)
    p = np.sin(2 * np.pi * t)
    for w in (0.1, 0.25, 0.5):
        x = np.pi * w
        assert series.windowed_peak(t, p, w).value == pytest.approx(np.sin(x) / x, rel=1e-6)
    # no window: the series itself; a window longer than the series: nothing
    centres, means = series.running_mean(t, p, 0.0)
    assert np.array_equal(centres, t) and np.array_equal(means, p)
    assert series.windowed_peak(t, p, 3.0) is None
    with pytest.raises(ValueError, match="window"):
        series.running_mean(t, p, -1e-3)


# --------------------------------------------------------------------------- validation

SERIES_FUNCTIONS = {
    "find_peak": lambda t, p: series.find_peak(t, p),
    "pulse_bounds": lambda t, p: series.pulse_bounds(t, p, 0),
    "pressure_impulse": lambda t, p: series.pressure_impulse(t, p),
    "first_peak_time": lambda t, p: series.first_peak_time(t, p),
    "contact_time": lambda t, p: series.contact_time(t, p, 0.5),
    "running_mean": lambda t, p: series.running_mean(t, p, 0.5),
    "acoustic_check": lambda t, p: series.acoustic_check(t, p, RHO0, C0, V, HALF),
}
BAD_SERIES = {
    "same length": ([0.0, 1.0, 2.0], [1.0, 2.0]),
    "at least 2 samples": ([0.0], [1.0]),
    "strictly increasing": ([0.0, 1.0, 1.0], [1.0, 2.0, 1.0]),
    "t contains non-finite": ([0.0, np.nan, 2.0], [1.0, 2.0, 1.0]),
    "p contains non-finite": ([0.0, 1.0, 2.0], [1.0, np.inf, 1.0]),
    "1-D": ([[0.0, 1.0]], [[1.0, 2.0]]),
}


@pytest.mark.quick
@pytest.mark.parametrize("fn", SERIES_FUNCTIONS.values(), ids=SERIES_FUNCTIONS.keys())
@pytest.mark.parametrize("problem", BAD_SERIES.keys())
def test_series_validation(fn, problem):
    t, p = BAD_SERIES[problem]
    with pytest.raises(ValueError, match=problem):
        fn(t, p)


@pytest.mark.quick
def test_parameter_validation():
    t, p = triangle()
    with pytest.raises(ValueError, match="threshold_fraction"):
        series.pulse_bounds(t, p, 30, 1.0)
    with pytest.raises(ValueError, match="peak_index"):
        series.pulse_bounds(t, p, len(p))
    with pytest.raises(ValueError, match="peak value"):
        series.pulse_bounds(t, p, 0)
    with pytest.raises(ValueError, match="fraction"):
        series.first_peak_time(t, p, 0.0)
    with pytest.raises(ValueError, match="global maximum"):
        series.first_peak_time(t, -p)
    with pytest.raises(ValueError, match="c0"):
        series.acoustic_theory(RHO0, 0.0, V)
    with pytest.raises(ValueError, match="half_width"):
        series.acoustic_check(t, p, RHO0, C0, V, -1.0)


def test_impact_window_spans_contact_to_the_floor_echo():
    # contact at 1 ms, a floor echo would return 2 * depth / c0 = 2 * 1 / 100 = 20 ms later
    t = np.linspace(0.0, 0.05, 5001)
    theory = series.acoustic_theory(1000.0, 100.0, 2.0)
    p = np.where(t >= 0.001, theory, 0.0) + np.where(t > 0.03, 5 * theory, 0.0)
    mask = series.impact_window(t, p, 1000.0, 100.0, 2.0, depth=1.0)
    inside = t[mask]
    assert inside[0] == pytest.approx(0.001 - 1e-5) and inside[-1] == pytest.approx(0.021, abs=1e-5)
    assert p[mask].max() == pytest.approx(theory)  # the late 6x event is outside
    assert not series.impact_window(t, np.zeros_like(t), 1000.0, 100.0, 2.0, depth=1.0).any()
