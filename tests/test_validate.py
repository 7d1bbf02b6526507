"""`taichi-sph validate`: the quick level runs and meets its goals; a goal that cannot be met is
reported missed with exit status 1; the registry's interface and usage errors."""

import dataclasses
import json
import math

import pytest

from taichi_sph import cli
from taichi_sph.config import scene
from taichi_sph.config.keys import PRESETS
from taichi_sph.io.hdf5 import _attr, _plain, same_scene_values
from taichi_sph.studies import validate
from taichi_sph.studies.validate import AtLeast, AtMost, Between, Check, Within


def main(*argv):
    """cli.main in this process (so that a check registered here is seen): its exit status."""
    try:
        return cli.main(list(argv))
    except SystemExit as exc:
        return exc.code


@pytest.fixture
def registry(monkeypatch):
    """A copy of the registry that a test may add to, restored afterwards."""
    monkeypatch.setattr(validate, "CHECKS", list(validate.registry()))
    return validate.CHECKS


@pytest.mark.slow
def test_the_quick_level_runs_and_meets_its_goals(tmp_path, capsys):
    code = main("validate", "--level", "quick", "--json", "--out", str(tmp_path), "--keep-awake", "off")
    document = json.loads(capsys.readouterr().out)
    rows = document["rows"]
    assert [r["check"] for r in rows] == [c.name for c in validate.registry() if c.level == "quick"]
    missed = [(r["check"], r["value"], r["goal"], r["result"]) for r in rows if r["met"] is not True]
    assert code == 0 and not missed, missed
    names = " ".join(r["check"] for r in rows)
    for claim in ("piston plateau", "piston front", "still tank", "acoustic mean / theory at P2 (seed)",
                  "acoustic mean / theory at P2 (accurate)", "overshoot at P2 (accurate)", "P2 impulse over c0",
                  "Martin & Moyce's clock", "the run's own clock"):
        assert claim in names, claim
    assert all(math.isfinite(r["value"]) and r["wall_s"] > 0 for r in rows)
    stamp = document["stamp"]
    assert stamp["level"] == "quick" and stamp["date"][:2] == "20" and stamp["commit"] and stamp["cpu"]
    assert stamp["backend"].startswith("cpu") and stamp["wall_s"] > 0
    assert json.loads((tmp_path / "validation.json").read_text())["rows"] == rows
    md = (tmp_path / "validation.md").read_text()
    assert f"**{len(rows)} of {len(rows)} goals met.**" in md and stamp["commit"] in md
    assert md.count("| met |") == len(rows)


def test_an_impossible_goal_is_missed_and_exits_1(registry, tmp_path, capsys):
    real = next(c for c in registry if c.level == "quick" and c.name == "piston plateau / theory (seed)")
    validate.register(dataclasses.replace(real, name="impossible: plateau below zero", goal=AtMost(-1.0)))
    code = main("validate", "--level", "quick", "--only", "impossible*", "--json", "--out", str(tmp_path))
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert code == 1
    assert len(rows) == 1 and rows[0]["met"] is False and rows[0]["result"] == "missed"
    assert 0.9 < rows[0]["value"] < 1.1  # measured, and then judged against the goal
    assert "| impossible: plateau below zero | at most -1 |" in (tmp_path / "validation.md").read_text()


def test_a_measure_that_cannot_say_is_missed_with_its_reason(registry, capsys):
    def no_contact():
        raise ValueError("the probe saw no contact")

    validate.register(Check("cannot measure", "quick", (), no_contact, AtMost(1.0), "here"))
    validate.register(Check("recorded only", "quick", (), lambda: 3.5, None, "here", unit="bar"))
    assert main("validate", "--level", "quick", "--only", "cannot*", "recorded*", "--json") == 1
    rows = {r["check"]: r for r in json.loads(capsys.readouterr().out)["rows"]}
    assert rows["cannot measure"]["met"] is False
    assert rows["cannot measure"]["result"] == "missed (the probe saw no contact)"
    assert rows["recorded only"]["met"] is None and rows["recorded only"]["value"] == 3.5
    assert main("validate", "--level", "quick", "--only", "recorded*") == 0  # a recorded row judges nothing


@pytest.mark.quick
def test_the_registry_refuses_a_duplicate_or_an_unknown_level(registry):
    check = Check("twice", "quick", (), lambda: 1.0, AtMost(2.0), "here")
    validate.register(check)
    with pytest.raises(ValueError, match="registered already"):
        validate.register(check)
    validate.register(dataclasses.replace(check, level="full"))  # the same row at the other level
    with pytest.raises(ValueError, match="level 'medium'"):
        validate.register(dataclasses.replace(check, level="medium"))


@pytest.mark.quick
def test_goals():
    assert Within(1.0, 0.05).met(1.05) and Within(1.0, 0.05).met(0.95) and not Within(1.0, 0.05).met(1.0501)
    assert Within(-2.0, 0.1).met(-2.2) and not Within(-2.0, 0.1).met(-1.7)
    assert AtMost(1.1).met(1.1) and not AtMost(1.1).met(1.1001)
    assert AtLeast(27).met(27) and not AtLeast(27).met(26)
    assert Between(75, 131).met(127) and not Between(75, 131).met(131.5) and not Between(75, 131).met(74)
    assert str(Within(1.0, 0.05)) == "within 5 % of 1" and str(Between(75, 131)) == "between 75 and 131"


def test_the_full_level_holds_the_docs_checks():
    names = [c.name for c in validate.registry() if c.level == "full"]
    assert sum(n.startswith("matrix V = ") and n.endswith("P2 peak (bar) (seed)") for n in names) == 12
    assert "matrix: matrix-report goals met, of 33 (accurate)" in names
    s1 = next(c for c in validate.registry() if c.name.startswith("dam break S1"))
    assert (s1.goal.low, s1.goal.high) == (75.0, 131.0)  # Lobovsky's band, read from the reference table


@pytest.mark.quick
@pytest.mark.parametrize("argv,message", [
    (("--level", "medium"), "--level medium: expected one of quick, full"),
    (("--only", "no-such-check"), "--only no-such-check: no quick check matches"),
    (("--fp", "16"), "--fp 16: expected 32 or 64"),
])
def test_usage_errors_exit_2(argv, message, capsys):
    assert main("validate", *argv) == 2
    assert message in capsys.readouterr().err


def test_a_stopped_validation_keeps_the_rows_it_made(registry, tmp_path):
    def ctrl_c():
        raise KeyboardInterrupt

    validate.register(Check("made first", "quick", (), lambda: 1.0, AtMost(2.0), "here"))
    validate.register(Check("stopped here", "quick", (), ctrl_c, AtMost(2.0), "here"))
    assert main("validate", "--level", "quick", "--only", "made first", "stopped here", "--out", str(tmp_path)) == 130
    md = (tmp_path / "validation.md").read_text()
    assert "**Unfinished: 1 of the 2 rows asked for.**" in md
    assert "| made first |" in md and "| stopped here |" not in md
    stamp = json.loads((tmp_path / "validation.json").read_text())["stamp"]
    assert stamp["finished"] is False and stamp["rows_done"] == 1


def test_only_picks_rows_in_the_order_of_its_patterns():
    names = [c.name for c in validate.select("full", ["still tank*", "piston plateau*", "still tank 2 s: surface*"])]
    assert names == ["still tank 2 s: worst probe / rho0 g (H - z) - 1", "still tank 2 s: surface drift (dx)",
                     "still tank 2 s: largest speed / sqrt(g H)", "piston plateau / theory (seed)",
                     "piston plateau / theory (accurate)"]


def test_a_run_kept_in_the_runs_folder_is_read_again(tmp_path, capsys):
    argv = ("validate", "--level", "quick", "--only", "piston plateau / theory (seed)", "--runs", str(tmp_path),
            "--json")
    assert main(*argv) == 0
    first = json.loads(capsys.readouterr().out)
    assert main(*argv) == 0
    second = json.loads(capsys.readouterr().out)
    assert [r["kept"] for r in first["runs"]] == [False] and [r["kept"] for r in second["runs"]] == [True]
    assert second["rows"][0]["value"] == first["rows"][0]["value"]


def test_a_kept_run_is_made_again_when_its_preset_changed_in_the_code(tmp_path, capsys, monkeypatch):
    """The scene's text and overrides name a preset; what the preset sets lives in the code, so a
    kept run must also agree in its resolved values (a preset's scheme changed, fb958f0)."""
    argv = ("validate", "--level", "quick", "--only", "piston plateau / theory (seed)", "--runs", str(tmp_path),
            "--json")
    assert main(*argv) == 0
    capsys.readouterr()
    monkeypatch.setitem(PRESETS["seed"], ("time", "shepard_every"), 20)
    assert main(*argv) == 0
    again = json.loads(capsys.readouterr().out)
    assert [r["kept"] for r in again["runs"]] == [False]


def test_scene_values_compare_the_keys_a_run_file_recorded():
    s = scene.load("piston2d")
    recorded = {k: _plain(_attr(v)) for k, v in s.flat().items()}
    assert same_scene_values({**recorded, "source": "elsewhere.toml"}, s)  # where it was loaded from: not a value
    assert same_scene_values({k: v for k, v in recorded.items() if k != "fluid.mixture"}, s)  # a key added since
    assert not same_scene_values({**recorded, "time.scheme": "symplectic"}, s)
    assert not same_scene_values({**recorded, "resolution.dx": recorded["resolution.dx"] * 2}, s)
