"""taichi-sph study: the Richardson extrapolation and the error bookkeeping on synthetic inputs,
option checks, the outputs of a stubbed study and one tiny real one."""

import argparse
import csv
import math

import numpy as np
import pytest

from taichi_sph.analysis import run_measures
from taichi_sph.errors import UsageError
from taichi_sph.studies import study, study_report


@pytest.mark.quick
def test_spread_is_relative_to_the_finest_dx():
    got = study_report.spread({0.04: 12.0, 0.02: 11.0, 0.01: 10.0})
    assert got == pytest.approx({0.04: 0.2, 0.02: 0.1, 0.01: 0.0})
    assert study_report.spread({}) == {}
    assert math.isnan(study_report.spread({0.02: 1.0, 0.01: 0.0})[0.02])  # finest is 0: undefined
    assert math.isnan(study_report.spread({0.02: 1.0, 0.01: math.nan})[0.02])


# --------------------------------------------------------------------------- Richardson


@pytest.mark.quick
@pytest.mark.parametrize("order", [1.0, 1.7, 2.0, 4.0])
@pytest.mark.parametrize("coarsest", [0.2, -0.1])
@pytest.mark.parametrize("dxs", [(0.04, 0.02, 0.01), (0.09, 0.06, 0.04), (0.08, 0.04, 0.02, 0.01)])
def test_richardson_gives_back_the_limit_and_order_of_an_analytic_sequence(order, coarsest, dxs):
    limit = 15.0e5  # f = f* + C h^p, C making the coarsest of the three finest 20 % above or 10 % below f*
    coefficient = coarsest * limit / dxs[-3] ** order
    fit = study_report.richardson({h: limit + coefficient * h ** order for h in dxs})
    assert fit.defined and fit.note == ""
    assert fit.order == pytest.approx(order, rel=1e-9)
    assert fit.value == pytest.approx(limit, rel=1e-12)
    assert fit.ratio == pytest.approx(dxs[-2] / dxs[-1])


@pytest.mark.quick
def test_richardson_uses_the_three_finest():
    # the coarsest point is off the power law; the three finest are on it
    values = {0.08: 99.0, 0.04: 10 + 0.04 ** 2, 0.02: 10 + 0.02 ** 2, 0.01: 10 + 0.01 ** 2}
    fit = study_report.richardson(values)
    assert fit.order == pytest.approx(2.0) and fit.value == pytest.approx(10.0, rel=1e-12)


@pytest.mark.parametrize("values,reason", [
    ({0.04: 18.0, 0.02: 20.0, 0.01: 19.0}, "non-monotone"),  # up, then down
    ({0.04: 18.0, 0.02: 19.0, 0.01: 19.0}, "converged"),  # the two finest agree
    ({0.04: 18.0, 0.02: 19.0, 0.01: 19.0 * (1 + 1e-7)}, "converged"),  # within CONVERGED: rounding
    ({0.04: 19.0, 0.02: 19.0, 0.01: 18.0}, "not converging"),  # no change, then a change
    ({0.04: 18.0, 0.02: 18.5, 0.01: 20.0}, "not converging"),  # the finest change is the larger
    ({0.04: 18.0, 0.02: 18.5, 0.01: 19.0}, "not converging"),  # equal changes: p = 0
    ({0.02: 18.0, 0.01: 19.0}, "three needed"),
    ({0.04: 18.0, 0.02: math.nan, 0.01: 19.0}, "missing"),
    ({0.04: 18.0, 0.03: 18.5, 0.01: 19.0}, "ratios differ"),
])
def test_richardson_order_is_undefined_and_the_value_the_finests(values, reason):
    fit = study_report.richardson(values)
    assert not fit.defined and math.isnan(fit.order)
    assert fit.value == values[min(values)]
    assert reason in fit.note


def test_an_empty_sequence_has_no_extrapolation():
    fit = study_report.richardson({})
    assert math.isnan(fit.value) and not fit.defined and "three needed" in fit.note


# --------------------------------------------------------------------------- rows


THEORY = 1000.0 * 350.0 * 4.0 * (1 + 2 * 4.0 / 350.0)
EXPERIMENT = 16.98e5


def _run(case, preset, dx, values, wall, h=1.3, c0=350.0, status="ok", problems=None):
    return dict(case=case, preset=preset, dx=dx, h_over_dx=h, c0=c0, particles=int(1 / dx ** 2), steps=int(10 / dx),
                wall_s=wall, compile_s=1.0, theory=THEORY, experiment=EXPERIMENT if case == "plate" else math.nan,
                values=values, problems=problems or {}, status=status)


def _plate_runs():
    """The seed's P2 peak f = 20 bar - 40 bar/m * h (order 1), the accurate's 14.5 bar + 500 bar/m^2 h^2."""
    runs = []
    for dx, wall in ((0.04, 0.2), (0.02, 1.0), (0.01, 5.0)):
        runs.append(_run("plate", "seed", dx, {"acoustic mean": 0.9 * THEORY, "P2 peak": 20e5 - 40e5 * dx}, wall))
        runs.append(_run("plate", "accurate", dx, {"acoustic mean": (1 - dx) * THEORY,
                                                   "P2 peak": 14.5e5 + 500e5 * dx ** 2}, wall / 2))
    return runs


def test_measure_rows_carry_both_presets_their_references_and_the_models_error():
    runs = _plate_runs()
    rows = study_report.measure_rows(runs)
    assert len(rows) == 12 and {r["preset"] for r in rows} == {"seed", "accurate"}
    assert "error" not in runs[0] and "values" in runs[0]  # the input is left alone
    acoustic = [r for r in rows if r["measure"] == "acoustic mean" and r["preset"] == "accurate"]
    assert [r["error"] for r in acoustic] == pytest.approx([-0.04, -0.02, -0.01])
    assert all(r["reference"] == THEORY and r["reference_is"] == "theory" for r in acoustic)
    assert all(math.isnan(r["model_error"]) for r in acoustic)  # no experiment for the acoustic mean
    for preset, limit, order in (("seed", 20e5, 1.0), ("accurate", 14.5e5, 2.0)):
        peak = [r for r in rows if r["measure"] == "P2 peak" and r["preset"] == preset]
        assert all(r["reference_is"] == "Richardson" for r in peak)
        assert [r["reference"] for r in peak] == pytest.approx([limit] * 3)
        assert [r["order"] for r in peak] == pytest.approx([order] * 3)
        assert [r["error"] for r in peak] == pytest.approx([(r["value"] - limit) / limit for r in peak])
        assert [r["model_error"] for r in peak] == pytest.approx([r["value"] / EXPERIMENT - 1 for r in peak])
        assert peak[-1]["spread"] == 0.0  # each preset's curve is its own
    fits = {f["preset"]: f for f in study_report.extrapolations(rows)}
    assert fits["seed"]["fit"].value == pytest.approx(20e5)
    assert fits["accurate"]["model_error"] == pytest.approx(14.5 / 16.98 - 1)
    assert fits["accurate"]["dxs"] == [0.04, 0.02, 0.01]


def test_a_non_monotone_peak_is_measured_against_the_finest():
    runs = [_run("plate", "seed", dx, {"acoustic mean": THEORY, "P2 peak": v}, 1.0)
            for dx, v in ((0.04, 18e5), (0.02, 20e5), (0.01, 19e5))]
    peak = [r for r in study_report.measure_rows(runs) if r["measure"] == "P2 peak"]
    assert [r["reference_is"] for r in peak] == ["finest dx"] * 3 and all(math.isnan(r["order"]) for r in peak)
    assert [r["error"] for r in peak] == pytest.approx([18 / 19 - 1, 20 / 19 - 1, 0.0])
    assert "non-monotone" in study_report.markdown(study_report.measure_rows(runs))


def test_a_failed_run_and_a_measure_that_could_not_be_made_are_nan_with_the_reason():
    runs = [_run("piston", "seed", 0.04, {"plateau": THEORY, "front z075": 1.2 * THEORY, "front z040": math.nan},
                 1.0, problems={"front z040": "p never reaches the level"}),
            _run("piston", "seed", 0.02, {m: math.nan for m in run_measures.MEASURES["piston"]}, math.nan,
                 status="failed: killed")]
    rows = study_report.measure_rows(runs)
    assert [(r["measure"], r["dx"]) for r in rows] == [(m, dx) for m in ("plateau", "front z075", "front z040")
                                                       for dx in (0.04, 0.02)]  # a curve's rows together
    coarse, fine = rows[::2], rows[1::2]
    assert coarse[1]["error"] == pytest.approx(0.2)
    assert math.isnan(coarse[2]["error"]) and "front z040: p never reaches" in coarse[2]["status"]
    assert all(math.isnan(r["error"]) and r["status"] == "failed: killed" for r in fine)
    assert math.isnan(coarse[0]["spread"])  # the finest run failed


def test_dominance_counts_points_at_most_as_costly_and_as_wrong():
    better = [(1.0, 0.1), (4.0, 0.01)]
    assert study_report.dominated(better, [(2.0, 0.2), (5.0, 0.05), (0.5, 0.5)]) == 2  # nothing is cheaper than 0.5 s
    assert study_report.dominated(better, [(2.0, 0.05)]) == 0  # cheaper than the 4 s point, better than the 1 s one
    assert study_report.dominated(better, [(1.0, 0.1)]) == 1  # equal counts
    assert study_report.dominated([(math.nan, 0.0)], [(1.0, 1.0)]) == 0
    d = {(x["case"], x["measure"]): x for x in study_report.dominance(study_report.measure_rows(_plate_runs()))}
    # the accurate runs take half the time; their P2 peaks err less against their own limit at every dx
    assert (d["plate", "P2 peak"]["dominated"], d["plate", "P2 peak"]["of"]) == (3, 3)
    assert d["plate", "P2 peak"]["back"] == 0


# --------------------------------------------------------------------------- measures


def test_timed_wall_replaces_each_variants_first_step():
    # steps 0 (plain) and 3 (Shepard) compile; plain steps take 1, Shepard steps 2
    durations = [10.0, 1.0, 1.0, 7.0, 1.0, 2.0]
    kinds = [False, False, False, True, False, True]
    wall, compile_s = study.timed_wall(durations, kinds)
    assert wall == pytest.approx(1 + 1 + 1 + 2 + 1 + 2)
    assert compile_s == pytest.approx(9 + 5)
    assert study.timed_wall([5.0], [False]) == (0.0, 5.0)


def test_piston_and_plate_values():
    t = np.linspace(0.0, 0.008, 81)
    p = np.where(t > 0.002, 2.0, 1.0)
    p[-1] = 100.0  # the last sample (t = end) is outside the open window
    assert run_measures.piston_value(t, p, 0.008) == pytest.approx(2.0)
    # a plate probe: contact at 1 ms, a 10 bar pulse, then a later 50 bar echo after 2 depth / c0
    c0, depth = 350.0, 1.0
    t = np.linspace(0.0, 0.02, 2001)
    p = np.where(t >= 0.001, 2e5, 0.0)
    p[np.argmin(abs(t - 0.002))] = 10e5
    p[t > 0.001 + 2 * depth / c0 + 1e-4] = 50e5
    assert run_measures.plate_value(t, p, 1000.0, c0, 4.0, depth) == pytest.approx(10e5)
    assert math.isnan(run_measures.plate_value(t, np.zeros_like(t), 1000.0, c0, 4.0, depth))


def test_front_peak_is_the_front_not_the_floors_echo():
    # a probe 0.4 m above the floor: the front arrives at 6 ms with a 1.3x spike, the echo at 14 ms doubles p
    c0, theory, height = 100.0, 2.08e5, 0.4
    t = np.linspace(0.0, 0.02, 2001)
    p = np.where(t >= 0.006, theory, 0.0)
    p[np.argmin(abs(t - 0.0062))] = 1.3 * theory
    p[t >= 0.006 + 2 * height / c0 + 1e-4] = 2 * theory
    assert run_measures.front_peak(t, p, theory, c0, height) == pytest.approx(1.3 * theory)
    with pytest.raises(ValueError, match="never reaches"):
        run_measures.front_peak(t, np.zeros_like(t), theory, c0, height)


def test_plate_reference_is_the_experiments_p2_peak():
    pa, _ = study.plate_reference_pa()
    assert pa == pytest.approx(16.98e5)


# --------------------------------------------------------------------------- options


def _args(**kw):
    base = dict(out_dir="unused", dx="0.04", cases="piston", presets="seed,accurate", h_over_dx=None, c0=None,
                end=None, set=[], arch="cpu", fp="32", keep_awake="off")
    base.update(kw)
    return argparse.Namespace(**base)


@pytest.mark.quick
@pytest.mark.parametrize("option,value", [("dx", "0.04,-0.02"), ("dx", "0"), ("dx", "0.04,abc"), ("dx", ""),
                                          ("h_over_dx", "1.3,x"), ("c0", "-5"), ("cases", "piston,wave"),
                                          ("presets", "seed,fast"), ("presets", "")])
def test_bad_options_name_the_option(option, value):
    with pytest.raises(UsageError) as exc:
        study.specs_from_args(_args(**{option: value}))
    assert f"--{option.replace('_', '-')} {value}" in str(exc.value)


def test_a_preset_given_with_set_is_refused_for_presets():
    with pytest.raises(UsageError, match="--set numerics.preset=accurate: .*--presets"):
        study.specs_from_args(_args(set=["numerics.preset=accurate"]))


def test_bad_dx_on_the_command_line_exits_2(capsys):
    from taichi_sph import cli

    parser = argparse.ArgumentParser()
    study.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["study", "out", "--dx", "0.04,-1"])
    assert args.presets == "seed,accurate"  # both presets by default
    with pytest.raises(UsageError, match="--dx 0.04,-1"):
        study.cmd_study(args)
    if "study" in cli.COMMANDS:  # once cli.py is wired
        with pytest.raises(SystemExit) as exc:
            cli.main(["study", "out", "--dx", "0"])
        assert exc.value.code == 2 and "--dx 0" in capsys.readouterr().err


def test_specs_run_coarse_to_fine_with_the_presets_alternating():
    specs = study.specs_from_args(_args(dx="0.01,0.04,0.02", cases="plate,piston", h_over_dx="1.3,2"))
    assert [(s.case, s.h_over_dx, s.dx, s.preset) for s in specs[:4]] == [
        ("plate", 1.3, 0.04, "seed"), ("plate", 1.3, 0.04, "accurate"),
        ("plate", 1.3, 0.02, "seed"), ("plate", 1.3, 0.02, "accurate")]
    assert len(specs) == 24
    assert len({s.stem for s in specs}) == 24  # every run its own row file
    accurate = study.CaseSpec("plate", 0.04, None, None, None, "accurate")
    assert "numerics.preset=accurate" in accurate.overrides() and accurate.stem == "plate_accurate_dx0.04"
    assert accurate.load_scene().time.scheme == "symplectic1"
    assert study.CaseSpec("plate", 0.04, None, None, None).load_scene().time.scheme == "euler"
    # the piston scene's 1.1 m tank is too short for dx = 0.04: the study makes it taller
    assert "tank.height=1.17" in study.CaseSpec("piston", 0.04, None, None, None).overrides()
    fine = study.CaseSpec("piston", 0.02, None, None, None).overrides()
    assert not any(o.startswith("tank.height") for o in fine)
    assert "time.end=0.002" in study.CaseSpec("plate", 0.04, None, None, None).overrides()


# --------------------------------------------------------------------------- outputs


@pytest.mark.quick
def test_a_stubbed_study_writes_both_presets_to_csv_markdown_and_plot(tmp_path, monkeypatch):
    runs = _plate_runs()
    monkeypatch.setattr(study, "run_study", lambda specs, *a, **kw: runs)
    out = tmp_path / "study"
    assert study.cmd_study(_args(out_dir=str(out), dx="0.04,0.02,0.01", cases="plate")) == 0
    with open(out / "study.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == list(study_report.COLUMNS) and len(rows) == 12
    assert {(r["preset"], r["measure"]) for r in rows} == {(p, m) for p in ("seed", "accurate")
                                                           for m in ("acoustic mean", "P2 peak")}
    md = (out / "study.md").read_text()
    assert "| plate | seed | P2 peak | 0.04 |" in md and "| plate | accurate | P2 peak | 0.04 |" in md
    assert "Richardson, p = 2" in md and "## Which preset dominates" in md and "3 of 3" in md
    png = out / "study.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000  # six panels drawn


def test_tiny_piston_study_runs_both_presets(tmp_path, capsys):
    out = tmp_path / "study"
    # to 4 ms: the front passes the upper probe (0.25 m down at 2.5 ms), not yet the lower one (6 ms).
    # No Shepard step: one kernel variant to compile, which keeps the test short.
    args = _args(out_dir=str(out), dx="0.04", cases="piston", end=0.004, set=["time.shepard_every=0"])
    assert study.cmd_study(args) == 0
    with open(out / "study.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["measure"], r["preset"]) for r in rows] == [(m, p) for m in ("plateau", "front z075", "front z040")
                                                           for p in ("seed", "accurate")]
    theory = 1000 * 100 * 2 * (1 + 2 * 2 / 100)
    for r in rows:
        assert r["case"] == "piston" and float(r["dx"]) == 0.04 and float(r["c0"]) == 100.0
        assert int(r["particles"]) == 10 * 25 and int(r["steps"]) > 5 and float(r["wall_s"]) > 0
        assert float(r["reference"]) == pytest.approx(theory) and r["reference_is"] == "theory"
    plateau, upper, lower = rows[1::2]  # the accurate preset's
    assert float(plateau["value"]) == pytest.approx(theory, rel=0.05)
    assert float(upper["value"]) >= 0.95 * theory
    assert float(upper["error"]) == pytest.approx(float(upper["value"]) / theory - 1, abs=1e-5)  # 6 digits in CSV
    assert lower["value"] == "nan" and "front z040: p never reaches" in lower["status"]
    md = (out / "study.md").read_text()
    assert "| piston | seed | plateau | 0.04 |" in md and "| piston | accurate | front z075 | 0.04 |" in md
    assert (out / "study.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
