"""The README's and the docs' headline numbers, written from `taichi-sph validate`'s record.

A generated block in a Markdown file sits between two comments:

    <!-- validate: p2-table -->
    ... written by this module, never by hand ...
    <!-- /validate -->

`taichi-sph validate --level full --out docs/validation --docs .` re-measures the rows and
rewrites every block under the checkout; `taichi-sph validate --from docs/validation/validation.json
--docs .` rewrites them from a record already made. Each block's text comes from one
renderer of BLOCKS, which reads the record's rows by their names (the names come from the same
functions that register the rows, studies/validate_checks.py), so a number in a block is the
record's number. tests/test_validate_docs.py renders the shipped record and requires every block
in the README and docs/ to be what it gives: a typed edit, or a record that changed without its
blocks, fails the suite.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path

from taichi_sph.analysis import bubbly_shock
from taichi_sph.analysis.matrix import MODEL_ORDER, p2_side_by_side
from taichi_sph.analysis.reference_tables import load_reference
from taichi_sph.analysis.tables import markdown_table
from taichi_sph.errors import UsageError
from taichi_sph.sph import eos
from taichi_sph.studies import sweep
from taichi_sph.studies.validate_checks import (
    AIR_MATRIX_DX,
    GAS_PISTON_FULL,
    SceneRun,
    acoustic_range_row,
    matrix_goal_count,
    matrix_row,
    mean_log_ratio_row,
)
from taichi_sph.units import PA_PER_BAR, PERCENT

BLOCK = re.compile(r"(<!-- validate: (?P<name>[a-z0-9-]+) -->\n)(?P<body>.*?)(<!-- /validate -->)", re.DOTALL)
FILES = ("README.md", "docs/*.md")  # where blocks are looked for, under the checkout given to --docs


class Record:
    """A validate record (validation.json's dict): its stamp and its rows by name."""

    def __init__(self, document: dict, source: str = "the record"):
        self.stamp = document["stamp"]
        self.rows = {r["check"]: r for r in document["rows"]}
        self.source = source

    def value(self, name: str) -> float:
        """A row's value; UsageError naming the row when the record lacks it or did not measure it."""
        row = self.rows.get(name)
        if row is None:
            raise UsageError(f"{self.source} has no row {name!r}: run `taichi-sph validate --level full` "
                             f"(`--only '{name}'` for this one) and write its record first")
        if row["value"] is None or not math.isfinite(float(row["value"])):
            raise UsageError(f"{self.source}: row {name!r} has no value ({row['result']})")
        return float(row["value"])

    def optional(self, name: str) -> float | None:
        return self.value(name) if name in self.rows else None

    def stamp_text(self) -> str:
        s = self.stamp
        vm = ", a virtual machine" if s.get("virtual_machine") else ""
        return (f"{s['date']}, commit {s['commit']}, {s['cpu']} ({s['cores']} cores{vm}), {s['backend']}, "
                f"`{s['command']}`")


# --------------------------------------------------------------------------- the blocks


def _range(low: float, high: float, spec: str) -> str:
    return f"{low:{spec}}" if format(low, spec) == format(high, spec) else f"{low:{spec}}-{high:{spec}}"


TABLE_MODELS = (*MODEL_ORDER, "cushion")  # the README's P2 columns: the run models and the lumped cushion


def _c0(model: str, case) -> float | None:
    """The c0 part of a matrix row's name: the seed's for the presets, none for the physical models."""
    return None if model in ("air", "cushion") else case.c0


def p2_table(record: Record) -> str:
    """The P2 peak of each model over the seed's matrix beside the experiment (the matrix report's table)."""
    peaks: dict[tuple[float, float, str], float] = {}
    for case in sweep.matrix_cases():
        for model in TABLE_MODELS:
            value = record.value(matrix_row(model, case.velocity, case.aeration, _c0(model, case), "P2 peak (bar)"))
            peaks[(case.aeration, case.velocity, model)] = value
    lines = p2_side_by_side(peaks, list(TABLE_MODELS), load_reference())
    lines += ["", f"Measured by `taichi-sph validate --level full`: {record.stamp_text()}; seed and accurate at "
                  f"dx = 0.01, air at dx = {AIR_MATRIX_DX:g}; cushion: the lumped air cushion on the air scene's "
                  "constants (docs/physics.md §17, `taichi-sph cushion --matrix`), no run "
                  "([docs/validation/validation.md](docs/validation/validation.md) lists each run, and which "
                  "were read from an earlier validate's files)."]
    return "\n".join(lines)


def matrix_goals(record: Record) -> str:
    """How many matrix-report goals each preset meets, and the ranges of its acoustic check."""
    count = matrix_goal_count()
    parts = []
    for preset in ("seed", "accurate"):
        met = record.value(f"matrix: matrix-report goals met, of {count} ({preset})")

        def span(field_name: str, water: str, spec: str, preset: str = preset) -> str:
            return _range(record.value(acoustic_range_row(preset, field_name, water, "lowest")),
                          record.value(acoustic_range_row(preset, field_name, water, "highest")), spec)

        parts.append(f"the {preset} preset meets **{met:.0f}** of the {count} `matrix-report` goals, with the "
                     f"acoustic-phase mean at {span('ratio', 'pure water', '.3f')} of rho0 c0 V (1 + 2V/c0) "
                     f"in pure water and {span('ratio', 'aerated', '.3f')} aerated, overshoot "
                     f"{span('overshoot', 'pure water', '.2f')} pure and {span('overshoot', 'aerated', '.2f')} "
                     "aerated")
    return f"{parts[0][0].upper()}{parts[0][1:]}; {parts[1]}."


def air(record: Record) -> str:
    """The gas piston's worst errors over the full level's impact numbers, and the air model's
    P2 over the experiment, pure water and aerated."""
    dx, numbers = GAS_PISTON_FULL
    peak = max(abs(record.value(f"gas piston S = {s:g}: peak air pressure / theory") - 1) for s in numbers)
    time = max(abs(record.value(f"gas piston S = {s:g}: time to the peak / theory") - 1) for s in numbers)
    air_pure, air_aerated = _experiment_ratios(record, "air")
    cushion_pure, cushion_aerated = _experiment_ratios(record, "cushion")
    return (f"The gas piston's peak is within {peak * PERCENT:.2f} % of the theory and its time within "
            f"{time * PERCENT:.2f} % over impact numbers {min(numbers):g}-{max(numbers):g} at dx = {dx:g}; the "
            f"plate through the air at dx = {AIR_MATRIX_DX:g} reads {_range(min(air_pure), max(air_pure), '.2f')} "
            f"times the experiment's P2 in pure water and {_range(min(air_aerated), max(air_aerated), '.1f')} "
            f"times aerated (mean \\|ln\\| {record.value(mean_log_ratio_row('air')):.2f}); the lumped cushion "
            f"(the air escaping from under the plate, docs/physics.md §17) "
            f"{_range(min(cushion_pure), max(cushion_pure), '.2f')} and "
            f"{_range(min(cushion_aerated), max(cushion_aerated), '.1f')} times (mean \\|ln\\| "
            f"{record.value(mean_log_ratio_row('cushion')):.2f}; the goal is 0.15) "
            f"(`taichi-sph validate --level full`: {record.stamp_text()}).")


def _experiment_ratios(record: Record, model: str) -> tuple[list[float], list[float]]:
    """A physical model's P2 / experiment over the cases with an experiment: pure, aerated."""
    reference = load_reference()
    pure, aerated = [], []
    for case in sweep.matrix_cases():
        ref = reference.peak(case.aeration, case.velocity, "P2")
        if ref is None or ref.experiment_bar is None:
            continue
        value = record.value(matrix_row(model, case.velocity, case.aeration, None, "P2 peak / experiment"))
        (pure if case.aeration == 0 else aerated).append(value)
    return pure, aerated


def air_matrix(record: Record) -> str:
    """The air model's matrix beside the accurate preset's: P2 against the experiment, P2's rise
    time, and the larger edge peak over the centre's (the experiment's too)."""
    reference = load_reference()
    rows = []
    for case in sweep.matrix_cases():
        def row(model: str, what: str, case=case) -> float:
            c0 = None if model == "air" else case.c0
            return record.value(matrix_row(model, case.velocity, case.aeration, c0, what))
        refs = [reference.peak(case.aeration, case.velocity, n) for n in ("P2", "P1", "P3")]
        exp = [None if r is None else r.experiment_bar for r in refs]
        exp_edge = max(exp[1:]) / exp[0] if all(e is not None for e in exp) else None
        air_p2 = row("air", "P2 peak (bar)")
        rows.append((f"{case.aeration * PERCENT:g} %" if case.aeration else "0", f"{case.velocity:g}",
                     f"{air_p2:.2f}", f"{piston_shock_bar(case.velocity, case.aeration):.2f}",
                     "-" if exp[0] is None else f"{exp[0]:g}",
                     "-" if exp[0] is None else f"{air_p2 / exp[0]:.2f}",
                     f"{row('accurate', 'P2 rise time (ms)'):.3f} / {row('air', 'P2 rise time (ms)'):.3f}",
                     f"{row('accurate', 'edge / centre peak'):.2f} / {row('air', 'edge / centre peak'):.2f} / "
                     + ("-" if exp_edge is None else f"{exp_edge:.2f}")))
    header = ("aeration", "V (m/s)", "P2, air (bar)", "piston shock (bar)", "experiment (bar)", "air / exp.",
              "P2 rise (ms): accurate / air", "edge / centre peak: accurate / air / experiment")
    return "\n".join(markdown_table(header, rows) + [
        "", f"`taichi-sph validate --level full`: {record.stamp_text()}. The air at dx = {AIR_MATRIX_DX:g}, the "
            "accurate preset (the seed's fitted c0) at dx = 0.01; piston shock: the one-dimensional shock a "
            "piston at V drives into the scene's water or bubbly mixture (Eq. 16.4, analysis/bubbly_shock.py; "
            "rho0 c0 V (1 + 2V/c0) in pure water); rise: from a tenth of the peak to the peak; edge / centre: "
            "the larger of P1 and P3 over P2, each the impact's peak."])


def cushion_matrix(record: Record) -> str:
    """The lumped cushion over the seed's matrix: P2, the state at its peak, and P2 and its
    impulse against the experiment beside the air model's."""
    reference = load_reference()
    rows = []
    for case in sweep.matrix_cases():
        v, a = case.velocity, case.aeration

        def row(model: str, what: str, v: float = v, a: float = a) -> float | None:
            return record.optional(matrix_row(model, v, a, None, what))

        def ratio(value: float | None) -> str:
            return "-" if value is None else f"{value:.2f}"

        ref = reference.peak(a, v, "P2")
        rows.append((f"{a * PERCENT:g} %" if a else "0", f"{v:g}", f"{row('cushion', 'P2 peak (bar)'):.2f}",
                     f"{row('cushion', 'gap at the peak (um)'):.0f}",
                     f"{row('cushion', 'peak after the nominal contact h0 / V (ms)'):.3f}",
                     "-" if ref is None or ref.experiment_bar is None else f"{ref.experiment_bar:g}",
                     ratio(row("cushion", "P2 peak / experiment")),
                     ratio(row("cushion-square", "P2 peak / experiment")), ratio(row("air", "P2 peak / experiment")),
                     ratio(row("cushion", "P2 impulse / experiment")),
                     ratio(row("cushion-square", "P2 impulse / experiment")),
                     ratio(row("air", "P2 impulse / experiment"))))
    header = ("aeration", "V (m/s)", "P2, cushion (bar)", "gap at its peak (um)", "peak after h0 / V (ms)",
              "experiment (bar)", "cushion / exp.", "square / exp.", "air / exp.", "impulse: cushion / exp.",
              "square", "air (a lower bound)")
    return "\n".join(markdown_table(header, rows) + [
        "", f"`taichi-sph validate --level full`: {record.stamp_text()}. Mean |ln(P2 / experiment)| over the 11 "
            f"cases: cushion {record.value(mean_log_ratio_row('cushion')):.3f}, square "
            f"{record.value(mean_log_ratio_row('cushion-square')):.3f}, air "
            f"{record.value(mean_log_ratio_row('air')):.3f} (goal 0.15). The cushion: `taichi-sph cushion "
            "plate2d_air --matrix`, the 2D strip, no run; square: `--shape square`, the experiment's square plate "
            "of the same side; the air: plate2d_air at dx = "
            f"{AIR_MATRIX_DX:g}; impulses: the seed's 1/2 P_max (dt_rise + dt_fall) of P2's main pulse against "
            "seed Table 5 (pure water only); the air's pulse outlasts its impact window, so its ratio is a "
            "lower bound."])


def piston_shock_bar(velocity: float, aeration: float) -> float:
    """Eq. 16.4 for plate2d_air's water at this aeration (its mixture's constants), in bar."""
    s = SceneRun("plate2d_air", (f"fluid.aeration={aeration:g}",)).load_scene()
    return bubbly_shock.shock_pressure(velocity, *eos.mixture_args(s)) / PA_PER_BAR


def dam_break(record: Record) -> str:
    """The dam break's front on both clocks and S1 against Lobovsky's band."""
    their = record.value("dam-break front on Martin & Moyce's clock: worst relative error of Z")
    own = record.value("dam-break front on the run's own clock: worst relative error of Z")
    s1 = record.optional("dam break S1 peak (mbar), dx = 0.00125")
    text = (f"Surge front at dx = 0.005 (worst of Martin & Moyce's points over T = 1 ... 3): "
            f"{their * PERCENT:.1f} % on their clock, {own * PERCENT:.1f} % on the run's own clock")
    if s1 is not None:
        row = record.rows["dam break S1 peak (mbar), dx = 0.00125"]
        text += f"; S1's peak at dx = 0.00125: {s1:.0f} mbar ({row['goal']}: {row['result']})"
    return text + f". Measured by `taichi-sph validate --level full`: {record.stamp_text()}."


BLOCKS: dict[str, Callable[[Record], str]] = {
    "p2-table": p2_table,
    "matrix-goals": matrix_goals,
    "air": air,
    "air-matrix": air_matrix,
    "cushion-matrix": cushion_matrix,
    "dam-break": dam_break,
}


# --------------------------------------------------------------------------- the files


def render(text: str, record: Record, where: str = "the text") -> str:
    """`text` with every block's body replaced by its renderer's output."""
    def body(match: re.Match) -> str:
        name = match["name"]
        if name not in BLOCKS:
            raise UsageError(f"{where}: block <!-- validate: {name} -->: unknown; expected one of "
                             f"{', '.join(BLOCKS)}")
        return f"{match[1]}{BLOCKS[name](record)}\n{match[4]}"
    return BLOCK.sub(body, text)


def documents(root: Path) -> list[Path]:
    return sorted({p for pattern in FILES for p in root.glob(pattern) if p.is_file()})


def update(root: str | Path, record: Record) -> list[Path]:
    """Rewrite the blocks of every Markdown file under `root` (FILES); the files that changed.
    Every file is rendered before any is written, so an error leaves them all as they were."""
    root = Path(root)
    if not (root / "README.md").is_file():
        raise UsageError(f"--docs {root}: no README.md there; expected the checkout whose docs to rewrite")
    new = {p: render(p.read_text(), record, str(p)) for p in documents(root)}
    changed = [p for p, text in new.items() if text != p.read_text()]
    for p in changed:
        p.write_text(new[p])
    return changed
