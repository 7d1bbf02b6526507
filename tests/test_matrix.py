"""The seed-matrix tools: sweep (run the matrix), matrix report (tables) and plots.

Two coarse runs (dx = 0.04 m, 2 ms) made with the CLI feed the report and plot tests; the
report's numbers are checked against values recomputed here straight from the HDF5 probe
series and the reference CSV, with code independent of taichi_sph.analysis.series. The sweep is
run on a two-case matrix whose first case the scene refuses, so it must go on to the next.
"""

import argparse
import csv
import re
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
from conftest import ROOT, SCENES

from taichi_sph.analysis import matrix, matrix_figures, reference_tables, series
from taichi_sph.cli import UsageError
from taichi_sph.platform import cluster
from taichi_sph.studies import cases as study_cases
from taichi_sph.studies import matrix_report, sweep

REFERENCE = reference_tables.reference_dir()
COARSE = ["resolution.dx=0.04", "time.end=0.002", "output.frame_every=0.0005"]
# (velocity m/s, aeration fraction, c0 m/s): pure water and the seed's 0.78 % level.
CASES = [(4.0, 0.0, 350.0), (5.0, 0.0078, 122.0)]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def cli_run(out: Path, velocity: float, aeration: float, c0: float) -> subprocess.Popen:
    sets = [f"plate.velocity={velocity:g}", f"fluid.aeration={aeration:g}", f"fluid.c0={c0:g}", *COARSE]
    args = [a for s in sets for a in ("--set", s)]
    return subprocess.Popen([sys.executable, "-m", "taichi_sph", "run", str(SCENES / "plate2d.toml"), *args,
                             "--out", str(out), "--quiet"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The two coarse runs, made side by side; named so that the names say nothing true."""
    folder = tmp_path_factory.mktemp("runs")
    outs = [folder / f"run{k}.h5" for k in range(len(CASES))]
    procs = [cli_run(out, *case) for out, case in zip(outs, CASES)]
    for proc in procs:
        stdout, stderr = proc.communicate(timeout=600)
        assert proc.returncode == 0, f"{stdout}\n{stderr}"
    return outs


def reference_peak(aeration_pct: float, velocity: float, probe: str, column: str = "experiment_bar") -> float:
    with open(REFERENCE / "plate_peak_pressures.csv") as f:
        rows = csv.DictReader(line for line in f if not line.startswith("#"))
        for r in rows:
            if (abs(float(r["aeration_pct"]) - aeration_pct) < 1e-9 and float(r["velocity_ms"]) == velocity
                    and r["probe"] == probe):
                return float(r[column])
    raise KeyError((aeration_pct, velocity, probe))


def read_case(path: Path):
    """(V, aeration, c0, rho0, plate width, probe time, {probe: series}) straight from the file."""
    with h5py.File(path, "r") as f:
        sv = f["scene"].attrs
        v, aeration, c0 = float(sv["plate.velocity"]), float(sv["fluid.aeration"]), float(f.attrs["c0"])
        rho0, width = float(sv["fluid.rho0"]), float(sv["plate.width"])
        t, series = f["probes/time"][...], {n: f[f"probes/{n}"][...] for n in ("P1", "P2", "P3")}
    return v, aeration, c0, rho0, width, t, series


def acoustic_ratio(t, p, rho0, c0, v, half_width) -> float:
    """Mean of p over [contact, contact + half_width / c0] over rho0 c0 v (1 + 2 v / c0),
    contact being where p first reaches 5 % of that pressure (linear between samples)."""
    theory = rho0 * c0 * v * (1 + 2 * v / c0)
    level = 0.05 * theory
    j = int(np.flatnonzero(p >= level)[0])
    t_contact = t[0] if j == 0 else t[j - 1] + (level - p[j - 1]) * (t[j] - t[j - 1]) / (p[j] - p[j - 1])
    t_relief = t_contact + half_width / c0
    ts = np.concatenate(([t_contact], t[(t > t_contact) & (t < t_relief)], [t_relief]))
    ps = np.interp(ts, t, p)
    mean = np.sum((ps[1:] + ps[:-1]) / 2 * np.diff(ts)) / (t_relief - t_contact)
    return mean / theory


# --------------------------------------------------------------------------- report


def test_report_numbers_equal_the_probe_series(runs, tmp_path):
    report = matrix_report.read_report(runs)
    assert len(report.cases) == 2
    for path in runs:
        v, aeration, c0, rho0, width, t, series = read_case(path)
        case = next(c for c in report.cases if c.path == path)
        assert (case.velocity, case.aeration, case.c0) == (v, aeration, c0)
        for name, p in series.items():
            peak = case.peak(name)
            experiment = reference_peak(aeration * 100, v, name)
            assert peak.sim_bar == pytest.approx(p.max() / 1e5, rel=1e-12)
            assert peak.experiment_bar == experiment
            assert peak.ratio_experiment == pytest.approx(p.max() / 1e5 / experiment, rel=1e-12)
        assert case.acoustic.ratio == pytest.approx(acoustic_ratio(t, series["P2"], rho0, c0, v, width / 2),
                                                    rel=1e-9)
        assert case.n_fluid == 150 * 25 and case.wall_time > 0

    text = matrix.write_report(report, tmp_path)
    assert (tmp_path / "report.md").read_text().strip() == text.strip()
    water = report.cases[0]
    assert f"| 4 | P2 | {water.peak('P2').sim_bar:.3f} | 16.98 | {water.peak('P2').ratio_experiment:.2f} |" in text
    assert "### Aeration 0.78 %, c0 = 122 m/s" in text
    with open(tmp_path / "peaks.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6
    row = next(r for r in rows if r["velocity_ms"] == "5.0" and r["probe"] == "P2")
    assert float(row["sim_bar"]) == pytest.approx(report.cases[1].peak("P2").sim_bar)
    assert float(row["experiment_bar"]) == 3.32
    with open(tmp_path / "acoustic.csv") as f:
        assert [float(r["ratio"]) for r in csv.DictReader(f)] == pytest.approx([c.acoustic.ratio for c in report.cases])


def test_impulses_sit_beside_table_5_for_pure_water_only(runs, tmp_path):
    report = matrix_report.read_report(runs)
    water, aerated = report.cases
    with h5py.File(water.path, "r") as f:
        t, p2 = f["probes/time"][...], f["probes/P2"][...]
    i = int(np.argmax(p2))
    threshold = 0.1 * p2[i]
    left = np.flatnonzero(p2[:i] <= threshold)
    # The pulse starts where P2 crosses 10 % of its peak on the way up.
    k = int(left[-1])
    t_start = t[k] + (threshold - p2[k]) * (t[k + 1] - t[k]) / (p2[k + 1] - p2[k])
    impulse = next(x for x in water.impulses if x.probe == "P2")
    assert impulse.seed_pa_s == pytest.approx(0.5 * p2[i] * (t_end_of(t, p2, i, threshold) - t_start), rel=1e-9)
    assert (impulse.experiment_pa_s, impulse.seed_sph_pa_s) == (207, 166)
    assert impulse.ratio_experiment == pytest.approx(impulse.seed_pa_s / 207)
    assert all(x.experiment_pa_s is None for x in aerated.impulses)
    text = matrix.write_report(report, tmp_path)
    section = text.split("## Pressure impulse")[1].split("## Acoustic")[0]
    assert "| 4 | P2" in section and "| 5 |" not in section


def t_end_of(t, p, i, threshold) -> float:
    right = np.flatnonzero(p[i + 1:] <= threshold)
    if not right.size:
        return float(t[-1])
    j = i + 1 + int(right[0])
    return float(t[j - 1] + (p[j - 1] - threshold) * (t[j] - t[j - 1]) / (p[j - 1] - p[j]))


def test_cases_come_from_scene_values_and_missing_references_show_a_dash(runs, tmp_path):
    misleading = tmp_path / "plate2d_V7_a1.6.h5"
    shutil.copy(runs[1], misleading)
    # A reference table without the 0.78 % V = 5 rows.
    ref = tmp_path / "reference"
    ref.mkdir()
    shutil.copy(REFERENCE / "plate_pressure_impulses.csv", ref)
    lines = (REFERENCE / "plate_peak_pressures.csv").read_text().splitlines()
    (ref / "plate_peak_pressures.csv").write_text(
        "\n".join(line for line in lines if not line.startswith("0.78,122,5,")) + "\n")
    report = matrix_report.read_report([misleading], reference=reference_tables.load_reference(ref))
    (case,) = report.cases
    assert (case.velocity, case.aeration, case.c0) == (5.0, 0.0078, 122.0)
    assert case.peak("P2").experiment_bar is None and case.peak("P2").ratio_experiment is None
    text = matrix.render_markdown(report)
    assert f"| 5 | P2 | {case.peak('P2').sim_bar:.3f} | - | - | - | - |" in text


def test_goals_say_which_are_met_and_by_how_much(runs, tmp_path):
    """Each goal recomputed here from the probe series and the reference CSV, with the
    reproduction's numbers (docs/reproduction.md: 5 % / 10 %, 1.2, 10 %, closer than the seed)."""
    report = matrix_report.read_report(runs)
    goals = {(g.case.path, g.goal): g for g in report.goals()}
    expected_met = overshoots_met = 0
    for path in runs:
        v, aeration, c0, rho0, width, t, series = read_case(path)
        pure = aeration == 0
        ratio = acoustic_ratio(t, series["P2"], rho0, c0, v, width / 2)
        mean = goals[(path, "acoustic mean / theory")]
        tolerance = 0.05 if pure else 0.10
        assert mean.value == pytest.approx(ratio, rel=1e-9)
        assert mean.met == (abs(ratio - 1) <= tolerance)
        assert mean.miss == pytest.approx(max(abs(ratio - 1) - tolerance, 0), abs=1e-9)
        overshoot = goals[(path, "overshoot")]
        case = next(c for c in report.cases if c.path == path)
        window = (t >= case.acoustic.t_contact) & (t <= case.acoustic.t_relief)
        value = series["P2"][window].max() / (ratio * rho0 * c0 * v * (1 + 2 * v / c0))
        assert overshoot.value == pytest.approx(value, rel=1e-9)
        assert overshoot.met == (value <= 1.2) and overshoot.miss == pytest.approx(max(value - 1.2, 0), abs=1e-9)
        expected_met += mean.met + overshoot.met
        overshoots_met += overshoot.met
        names = {g for (p, g) in goals if p == path}
        if not pure:
            assert names == {"acoustic mean / theory", "overshoot"}
            continue
        p2 = goals[(path, "P2 peak / experiment")]
        p2_ratio = series["P2"].max() / 1e5 / reference_peak(0, v, "P2")
        assert p2.value == pytest.approx(p2_ratio) and p2.met == (abs(p2_ratio - 1) <= 0.10)
        expected_met += p2.met
        for name in ("P1", "P3"):
            edge = goals[(path, f"{name} peak: relative error against the experiment")]
            experiment, seed_bar = reference_peak(0, v, name), reference_peak(0, v, name, "seed_sph_bar")
            ours, seed = abs(series[name].max() / 1e5 / experiment - 1), abs(seed_bar / experiment - 1)
            assert edge.value == pytest.approx(ours)
            assert edge.met == (ours < seed) and edge.miss == pytest.approx(max(ours - seed, 0))
            expected_met += edge.met
    assert len(goals) == 7
    text = matrix.write_report(report, tmp_path)
    assert f"**{expected_met} of 7 met**" in text and f"- overshoot: {overshoots_met} of 2 met" in text
    with open(tmp_path / "goals.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 7 and sum(r["met"] == "True" for r in rows) == expected_met


@pytest.mark.quick
def test_goal_thresholds_sit_where_the_goals_put_them():
    """Hand-made acoustic checks either side of each threshold."""
    def case(aeration, ratio, overshoot):
        acoustic = series.AcousticCheck(t_contact=0.0, t_relief=1e-3, mean=ratio, theory=1.0, ratio=ratio,
                                          peak=ratio * overshoot, overshoot=overshoot)
        return matrix.CaseReport(run=None, velocity=4.0, aeration=aeration, c0=350.0, seed_c0=350.0,
                                        rho0=1000.0, dx=0.01, status="complete", wall_time=1.0, n_fluid=1,
                                        steps=1, acoustic=acoustic)

    def checks(c):
        return {g.goal: g for g in matrix.goal_checks(c)}

    assert checks(case(0.0, 0.951, 1.199))["acoustic mean / theory"].met
    missed = checks(case(0.0, 0.94, 1.25))
    assert not missed["acoustic mean / theory"].met
    assert missed["acoustic mean / theory"].miss == pytest.approx(0.01)
    assert missed["overshoot"].miss == pytest.approx(0.05) and checks(case(0.0, 1.0, 1.199))["overshoot"].met
    assert checks(case(0.0078, 0.94, 1.0))["acoustic mean / theory"].met  # 10 % when aerated
    assert checks(case(0.0078, 1.11, 1.0))["acoustic mean / theory"].miss == pytest.approx(0.01)
    # no peak available: the pure-water peak goal cannot be judged
    assert checks(case(0.0, 1.0, 1.0))["P2 peak / experiment"].met is None


def test_matrix_report_command(runs, tmp_path, capsys):
    parser = argparse.ArgumentParser()
    matrix_report.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["matrix-report", *map(str, runs), "--out", str(tmp_path / "out")])
    assert args.plots is True
    assert matrix_report.cmd_matrix_report(args) == 0
    printed = capsys.readouterr().out
    assert "## Acoustic phase at P2" in printed and "plots:" in printed
    assert {"report.md", "peaks.csv", "impulses.csv", "acoustic.csv", "runs.csv", "goals.csv"} <= {
        p.name for p in (tmp_path / "out").iterdir()}
    bad = parser.parse_args(["matrix-report", str(runs[0]), "--out", str(tmp_path), "--threshold", "2"])
    with pytest.raises(UsageError, match="--threshold"):
        matrix_report.cmd_matrix_report(bad)


# --------------------------------------------------------------------------- plots


def test_plots_are_non_empty_pngs(runs, tmp_path):
    notes: list[str] = []
    paths = matrix_figures.write_plots(matrix_report.read_report(runs), tmp_path, notes=notes)
    names = {p.name for p in paths}
    assert {"series_run0.png", "series_run1.png", "peaks_vs_aeration_V4.png", "peaks_vs_aeration_V5.png",
            "plate_pressure_run0.png", "plate_pressure_run1.png"} == names, notes
    for path in paths:
        data = path.read_bytes()
        assert data.startswith(PNG_SIGNATURE) and len(data) > 1000


# --------------------------------------------------------------------------- sweep


@pytest.mark.quick
def test_matrix_takes_the_seed_sound_speeds_from_the_table():
    with open(REFERENCE / "plate_peak_pressures.csv") as f:
        table = {float(r["aeration_pct"]) / 100: float(r["sound_speed_ms"])
                 for r in csv.DictReader(line for line in f if not line.startswith("#"))}
    cases = sweep.matrix_cases()
    assert len(cases) == 12
    for case in cases:
        (c0,) = [c for a, c in table.items() if abs(a - case.aeration) < 1e-9]
        assert case.c0 == c0
    assert [c.c0 for c in cases[:4]] == [350, 122, 107, 86]
    assert cases[1].stem == "plate2d_V4_a0.78"
    command = study_cases.case_command(cases[1], Path("x.h5"), extra_overrides=["resolution.dx=0.02"])
    assert command[command.index("plate.velocity=4") - 1] == "--set"
    assert "fluid.aeration=0.0078" in command and "fluid.c0=122" in command
    assert command.index("fluid.c0=122") < command.index("resolution.dx=0.02")
    with pytest.raises(ValueError, match="aeration 0.5"):
        sweep.matrix_cases(aerations=(0.5,))


def test_sweep_goes_on_after_a_failure_and_skips_complete_runs(tmp_path):
    # aeration 0.5 is refused by the scene (fluid.aeration < 0.3), so that case fails at once.
    speeds = {0.0: 350.0, 0.5: 60.0}
    extra = ["resolution.dx=0.04", "time.end=0.001"]
    kwargs = dict(velocities=(4,), aerations=(0.5, 0.0), jobs=1, extra_overrides=extra, sound_speeds=speeds)
    seen = []
    first = sweep.run_matrix(tmp_path, on_result=seen.append, **kwargs)
    assert [r.status for r in first] == ["failed", "complete"] and len(seen) == 2
    failed, done = first
    assert failed.returncode == 2 and "fluid.aeration" in failed.message and failed.log.exists()
    with h5py.File(done.file, "r") as f:
        assert f.attrs["status"] == "complete" and f["scene"].attrs["plate.velocity"] == 4
    assert done.file.name == "plate2d_V4_a0.h5" and done.wall_time > 0

    stamp = done.file.stat().st_mtime_ns
    again = sweep.run_matrix(tmp_path, **kwargs)
    assert [r.status for r in again] == ["failed", "skipped"]
    assert done.file.stat().st_mtime_ns == stamp

    # The same file is stale for a sweep asking another resolution.
    state, why = study_cases.file_state(done.file, sweep.Case(4, 0, 350).load_scene(["resolution.dx=0.02"]),
                                        "cpu", 32)
    assert state == "stale" and "resolution.dx" in why


def test_sweep_refuses_overrides_of_its_own_keys_and_bad_lists(tmp_path):
    from taichi_sph.config.scene import SceneError

    with pytest.raises(SceneError, match="plate.velocity"):
        sweep.run_matrix(tmp_path, extra_overrides=["plate.velocity=3"])
    parser = argparse.ArgumentParser()
    sweep.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["sweep", str(tmp_path), "--velocities", "4,fast"])
    with pytest.raises(UsageError, match="--velocities"):
        sweep.cmd_sweep(args)
    args = parser.parse_args(["sweep", str(tmp_path), "--aerations", "0.3"])
    with pytest.raises(UsageError, match="aeration 0.3"):
        sweep.cmd_sweep(args)


@pytest.mark.quick
def test_each_case_gets_a_share_of_the_cores(monkeypatch):
    # The local cluster shares the cores among its workers and a case gets its worker's threads
    # (cluster.py; this was sweep._case_env before the cases ran on Dask).
    monkeypatch.delenv(cluster.THREADS_ENV, raising=False)
    monkeypatch.setattr(cluster.os, "cpu_count", lambda: 8)
    assert cluster.cores_per_worker(2) == 4
    assert cluster.cores_per_worker(16) == 1
    worker = SimpleNamespace(state=SimpleNamespace(nthreads=cluster.cores_per_worker(2),
                                                   total_resources={cluster.RESOURCE: 1}))
    assert cluster.case_env(cluster.Job("x", (), "x.log"), worker)[cluster.THREADS_ENV] == "4"
    assert cluster.THREADS_ENV not in cluster.case_env(cluster.Job("x", (), "x.log", cpu=False), worker)


def test_sweep_resumes_an_interrupted_case(runs, tmp_path):
    out = tmp_path / "plate2d_V4_a0.h5"
    shutil.copy(runs[0], out)
    with h5py.File(out, "a") as f:
        f.attrs["status"] = "interrupted"
    (result,) = sweep.run_matrix(tmp_path, velocities=(4,), aerations=(0,), jobs=1, extra_overrides=COARSE)
    assert result.status == "complete" and "resumed" in result.message
    assert "--resume" in result.log.read_text().splitlines()[0]
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "complete"


# --------------------------------------------------------------------------- models side by side


def relabel(source: Path, out: Path, scale: float, **scene_values: str) -> Path:
    """A copy of a run file whose scene says another model and whose P2 series is scaled."""
    shutil.copy(source, out)
    with h5py.File(out, "r+") as f:
        for key, value in scene_values.items():
            f["scene"].attrs[key.replace("__", ".")] = value
        f["probes/P2"][...] = f["probes/P2"][...] * scale
    return out


def test_the_models_sit_side_by_side_with_their_mean_log_ratio(runs, tmp_path):
    """One case as three models (the preset, the air): each its own P2 column and ratio, read
    from its own file, and the mean |ln(P2 / exp.)| of each column."""
    seed = runs[0]  # V = 4, pure water, c0 = 350
    accurate = relabel(seed, tmp_path / "b.h5", 0.5, numerics__preset="accurate")
    air = relabel(seed, tmp_path / "c.h5", 2.0, air__model="particles")
    report = matrix_report.read_report([air, seed, accurate])
    assert report.models() == ["seed", "accurate", "air"]
    text = matrix.render_markdown(report)
    table = text[text.index("## P2 by model"):text.index("## Peak gauge pressure")]
    header = next(line for line in table.splitlines() if line.startswith("| aeration"))
    assert "P2, seed (bar) | P2, accurate (bar) | P2, air (bar) | experiment (bar)" in header
    cells = next(line for line in table.splitlines() if line.startswith("| 0 |")).strip("|").split("|")
    values = [c.strip() for c in cells]
    assert values[:3] == ["0", "350", "4"]
    p2 = float(values[3])
    assert p2 > 0
    assert float(values[4]) == pytest.approx(0.5 * p2, abs=0.01) and float(values[5]) == pytest.approx(2 * p2, abs=0.01)
    experiment = reference_peak(0.0, 4.0, "P2")
    assert float(values[6]) == experiment
    ratios = [float(v) for v in values[8:11]]
    assert ratios == pytest.approx([p2 / experiment, 0.5 * p2 / experiment, 2 * p2 / experiment], abs=0.006)
    logs = [abs(np.log(r)) for r in (p2 / experiment, 0.5 * p2 / experiment, 2 * p2 / experiment)]
    assert (f"seed {logs[0]:.2f} (1 cases); accurate {logs[1]:.2f} (1 cases); air {logs[2]:.2f} (1 cases)"
            in table)
    # a second seed run of the same case is named, not silently mixed into the column
    again = relabel(seed, tmp_path / "d.h5", 3.0)
    text = matrix.render_markdown(matrix_report.read_report([seed, again]))
    assert re.search(r"seed: (run0|d)\.h5 shown; (d|run0)\.h5 also in the set", text)
