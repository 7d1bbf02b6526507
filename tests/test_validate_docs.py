"""The README's and docs' generated blocks (studies/validate_docs.py): written from validate's
record, never typed.

The shipped blocks must be exactly what the shipped record (docs/validation/validation.json)
renders to, so a hand-edited number, or a new record without its blocks rewritten, fails here.
The renderers are checked on a record made up here: a row's value lands in its cell, a missing
row is named, an unknown block is refused before any file is written, and the command line's
`--from FILE --docs ROOT` rewrites a checkout's blocks and is idempotent.
"""

import json
import math
import shutil

import pytest
from conftest import ROOT

from taichi_sph.cli import main
from taichi_sph.errors import UsageError
from taichi_sph.studies import sweep, validate, validate_checks, validate_docs

RECORD = ROOT / "docs" / "validation" / "validation.json"
README_BLOCKS = {"p2-table", "matrix-goals", "air"}


def shipped_record() -> validate_docs.Record:
    return validate_docs.Record(json.loads(RECORD.read_text()), str(RECORD))


@pytest.mark.quick
def test_the_shipped_blocks_are_what_the_shipped_record_renders():
    record = shipped_record()
    assert record.stamp["level"] == "full" and record.stamp["finished"]
    found = set()
    for path in validate_docs.documents(ROOT):
        text = path.read_text()
        found |= {(path.name, m["name"]) for m in validate_docs.BLOCK.finditer(text)}
        assert validate_docs.render(text, record, str(path)) == text, (
            f"{path.relative_to(ROOT)}: a generated block differs from {RECORD.relative_to(ROOT)}'s; run "
            "`taichi-sph validate --from docs/validation/validation.json --docs .`")
    assert {("README.md", name) for name in README_BLOCKS} <= found
    assert {("dambreak.md", "dam-break"), ("air.md", "air-matrix"), ("air.md", "cushion-matrix")} <= found


def made_up_record(value=lambda name: 1.0 + len(name) % 7 / 10) -> dict:
    """A full-level record with a value for every row, a goal-free stamp."""
    rows = [dict(check=c.name, level="full", goal=None if c.goal is None else str(c.goal), value=value(c.name),
                 unit=c.unit, met=None, result="-", wall_s=0.0, claim=c.claim, runs=[])
            for c in validate.select("full")]
    stamp = dict(date="2026-01-01 00:00 UTC", commit="abc1234", cpu="Test CPU", cores=2, virtual_machine=False,
                 backend="cpu (x64), f32", taichi="1.7.4", level="full", command="taichi-sph validate --level full",
                 wall_s=1.0, rows_done=len(rows), rows_asked=len(rows), finished=True)
    return dict(stamp=stamp, rows=rows, runs=[])


def table_row(text: str, aeration: str, velocity: str) -> list[str]:
    line = next(line for line in text.splitlines() if line.startswith(f"| {aeration} |")
                and line.split("|")[3].strip() == velocity)
    return [c.strip() for c in line.strip("|").split("|")]


def test_a_row_lands_in_its_cell_and_the_ratio_follows():
    seed_v4 = validate_checks.matrix_row("seed", 4.0, 0.0, 350.0, "P2 peak (bar)")
    air_v7 = validate_checks.matrix_row("air", 7.0, 0.0078, None, "P2 peak (bar)")
    cushion_v7 = validate_checks.matrix_row("cushion", 7.0, 0.0078, None, "P2 peak (bar)")
    values = {seed_v4: 12.345, air_v7: 45.6, cushion_v7: 7.89}
    record = validate_docs.Record(made_up_record(lambda name: values.get(name, 1.0)))
    text = validate_docs.p2_table(record)
    cells = table_row(text, "0", "4")
    assert cells[3] == "12.35"  # P2, seed
    assert cells[7] == "16.98"  # the experiment, from the reference table
    assert cells[9] == f"{12.345 / 16.98:.2f}"  # seed / exp.
    cells = table_row(text, "0.78 %", "7")
    assert cells[1] == "122" and cells[5] == "45.60" and cells[11] == f"{45.6 / 3.02:.2f}"
    assert cells[6] == "7.89" and cells[12] == f"{7.89 / 3.02:.2f}"  # the lumped cushion's column
    assert "commit abc1234, Test CPU (2 cores)" in text


def test_the_ranges_and_counts_come_from_their_rows():
    low = validate_checks.acoustic_range_row("accurate", "overshoot", "aerated", "lowest")
    high = validate_checks.acoustic_range_row("accurate", "overshoot", "aerated", "highest")
    goals = f"matrix: matrix-report goals met, of {validate_checks.matrix_goal_count()} (seed)"
    values = {low: 1.083, high: 1.123, goals: 13.0}
    text = validate_docs.matrix_goals(validate_docs.Record(made_up_record(lambda n: values.get(n, 1.0))))
    assert "The seed preset meets **13** of the 33" in text
    assert "the accurate preset meets **1** of the 33" in text
    assert "overshoot 1.00 pure and 1.08-1.12 aerated." in text


@pytest.mark.quick
def test_a_missing_row_is_named():
    document = made_up_record()
    name = validate_checks.matrix_row("air", 5.0, 0.0102, None, "P2 peak (bar)")
    document["rows"] = [r for r in document["rows"] if r["check"] != name]
    with pytest.raises(UsageError, match=r"has no row 'air matrix V = 5, aeration 1\.02 %"):
        validate_docs.p2_table(validate_docs.Record(document))
    document = made_up_record()
    next(r for r in document["rows"] if r["check"] == name)["value"] = math.nan
    with pytest.raises(UsageError, match="has no value"):
        validate_docs.p2_table(validate_docs.Record(document))


def checkout(tmp_path, extra_doc: str | None = None):
    """A README with every README block emptied, and docs/ with the dam-break block."""
    root = tmp_path / "checkout"
    (root / "docs").mkdir(parents=True)
    emptied = validate_docs.BLOCK.sub(lambda m: f"{m[1]}{m[4]}", (ROOT / "README.md").read_text())
    (root / "README.md").write_text(emptied)
    (root / "docs" / "dambreak.md").write_text("# Dam break\n\n<!-- validate: dam-break -->\n<!-- /validate -->\n")
    if extra_doc is not None:
        (root / "docs" / "extra.md").write_text(extra_doc)
    return root


def test_an_unknown_block_is_refused_before_any_file_is_written(tmp_path):
    root = checkout(tmp_path, "<!-- validate: p2-tabel -->\n<!-- /validate -->\n")
    before = {p: p.read_text() for p in root.rglob("*.md")}
    with pytest.raises(UsageError, match=r"extra\.md: block <!-- validate: p2-tabel -->: unknown; expected one of "
                                         r"p2-table"):
        validate_docs.update(root, validate_docs.Record(made_up_record()))
    assert {p: p.read_text() for p in root.rglob("*.md")} == before


def test_the_command_rewrites_a_checkout_from_a_record_and_is_idempotent(tmp_path, capsys):
    root = checkout(tmp_path)
    record = tmp_path / "validation.json"
    shutil.copy(RECORD, record)
    assert main(["validate", "--from", str(record), "--docs", str(root)]) == 0
    assert "README.md" in capsys.readouterr().err
    readme = (root / "README.md").read_text()
    assert readme == (ROOT / "README.md").read_text()  # the shipped README is its record's rendering
    assert "Surge front at dx = 0.005" in (root / "docs" / "dambreak.md").read_text()
    assert main(["validate", "--from", str(record), "--docs", str(root)]) == 0
    assert "all up to date" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["validate", "--from", str(record)])
    assert exit_info.value.code == 2
    assert "expected --docs ROOT too" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(SystemExit) as exit_info:
        main(["validate", "--from", str(tmp_path / "bad.json"), "--docs", str(root)])
    assert exit_info.value.code == 2
    assert "expected a validation.json" in capsys.readouterr().err


def test_every_matrix_case_has_its_rows_in_the_full_level():
    names = {c.name for c in validate.select("full")}
    for case in sweep.matrix_cases():
        for model in ("seed", "accurate"):
            assert validate_checks.matrix_row(model, case.velocity, case.aeration, case.c0, "P2 peak (bar)") in names
        for model in ("air", "cushion"):
            assert validate_checks.matrix_row(model, case.velocity, case.aeration, None, "P2 peak (bar)") in names
