"""`taichi-sph validate`: the analytic and experimental checks the docs claim, re-measured.

Each check is one row: what is measured, its goal, the value, met or missed, and the wall time
of the runs it reads. The checks are a registry, CHECKS; each entry says which runs it reads
(`cases`), how a value comes out of them (`measure`) and its goal (a row's types and the
built-in rows are studies/validate_checks.py's, the types re-exported here; the measures,
over the existing analysis, analysis/run_measures.py's). Adding a row is one call:

    from taichi_sph.analysis.run_measures import study_measure
    from taichi_sph.studies.validate import Check, SceneRun, Within, register

    register(Check(
        name="piston plateau / theory (accurate, dx = 0.02)",   # the row's label; unique within its level
        level="full",                                   # "quick" (coarse, CI) or "full" (the docs' resolutions)
        cases=(SceneRun("piston2d", ("numerics.preset=accurate", "resolution.dx=0.02")),),
        measure=study_measure("piston", "plateau"),     # measure(*one result per case) -> float
        goal=Within(1.0, 0.02),                         # or AtMost, AtLeast, Between; None: recorded only
        claim="docs/accuracy.md, goals for the accurate preset",
    ))

Runs are shared: two checks naming the same scene and overrides read one run. The runs are
made one at a time as the studies make theirs (studies/cases.py), each in a process of its own:
a SceneRun is a `taichi-sph run` to an HDF5 file (cases.run_files; a file in --runs DIR that is
a complete run of the same scene, backend and version is read instead) and gives the measure a
RunResult; a HardCaseRun runs a case of studies.hard_cases (cases.run_calls) and gives its
Outcome. Each row is judged as soon as its runs are made. A measure that raises ValueError, or
a run that blows up, makes its row missed with the reason.

`--level quick` runs the coarse rows (a few minutes; CI runs it, tests/test_validate.py);
`--level full` the rows at the docs' resolutions, from which the docs' tables come
(`taichi-sph validate --level full --out docs/validation`). Exit status 0 when every goal is
met, 1 when one is missed, 2 for a usage error.
"""

from __future__ import annotations

import contextlib
import fnmatch
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time as clock
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from taichi_sph.analysis.run_measures import RunResult
from taichi_sph.analysis.tables import markdown_table
from taichi_sph.errors import EXIT_INTERRUPTED, UsageError
from taichi_sph.io.hdf5 import read_run
from taichi_sph.platform import awake, backend, cluster
from taichi_sph.studies import cases, hard_cases
from taichi_sph.studies.validate_checks import (  # noqa: F401 (re-exported, for rows added elsewhere)
    AtLeast,
    AtMost,
    Between,
    Check,
    Goal,
    HardCaseRun,
    RunSpec,
    SceneRun,
    Within,
)
from taichi_sph.version import __version__

# --------------------------------------------------------------------------- the registry

LEVELS = ("quick", "full")

CHECKS: list[Check] = []  # the registry: the built-in checks (validate_checks) first, then any registered later


_builtin_registered = False


def registry() -> list[Check]:
    """Every registered check; the built-in ones are registered on first use (they read the
    reference tables, which importing the command line should not)."""
    global _builtin_registered
    if not _builtin_registered:
        _builtin_registered = True
        from taichi_sph.studies import validate_checks
        for check in validate_checks.builtin_checks():
            register(check)
    return CHECKS


def register(check: Check) -> Check:
    """Add a check to the registry; its (name, level) must be new."""
    registry()
    if check.level not in LEVELS:
        raise ValueError(f"check {check.name!r}: level {check.level!r}, expected one of {', '.join(LEVELS)}")
    if any((c.name, c.level) == (check.name, check.level) for c in CHECKS):
        raise ValueError(f"check {check.name!r} ({check.level}) is registered already")
    CHECKS.append(check)
    return check


# --------------------------------------------------------------------------- running


@dataclass
class Row:
    check: Check
    value: float = math.nan
    met: bool | None = None  # None: recorded only (no goal)
    wall_s: float = 0.0
    note: str = ""

    @property
    def result(self) -> str:
        if self.met is None:
            return "-" if not self.note else f"not measured ({self.note})"
        return ("met" if self.met else "missed") + (f" ({self.note})" if self.note else "")

    def as_dict(self) -> dict:
        c = self.check
        return dict(check=c.name, level=c.level, goal=None if c.goal is None else str(c.goal), value=self.value,
                    unit=c.unit, met=self.met, result=self.result, wall_s=self.wall_s, claim=c.claim,
                    runs=[k.stem for k in c.cases])


@dataclass
class Runner:
    """The runs the checks read, each made once into `folder` (one case at a time, as the studies
    run theirs: cases.run_files for a SceneRun, cases.run_calls for a HardCaseRun), and what
    became of them by run stem: the result, its wall time, or why it failed."""

    folder: Path
    arch: str = "cpu"
    fp: int = 32
    keep_awake: str = "off"
    results: dict[str, Any] = field(default_factory=dict)
    walls: dict[str, float] = field(default_factory=dict)
    failures: dict[str, str] = field(default_factory=dict)
    kept: set[str] = field(default_factory=set)  # runs taken from an earlier validate's files in `folder`

    def done(self, case: RunSpec) -> bool:
        return case.stem in self.results or case.stem in self.failures

    def get(self, case: RunSpec):
        """The run's result (a RunResult, or a hard case's Outcome); ValueError naming why it has none."""
        if case.stem in self.failures:
            raise ValueError(f"{case.stem}: {self.failures[case.stem]}")
        return self.results[case.stem]

    def run(self, runs: Sequence[RunSpec], on_done: Callable[[], None]) -> None:
        """Make every run not made yet; on_done() after each."""
        scene_runs = [r for r in runs if isinstance(r, SceneRun) and not self.done(r)]
        hard_runs = [r for r in runs if isinstance(r, HardCaseRun) and not self.done(r)]

        def scene_done(r: cases.CaseResult) -> None:
            if r.returncode == EXIT_INTERRUPTED:  # stopped, not made: it resumes when validate runs again
                return
            stem, kept = r.case.stem, r.status == "skipped"
            # a kept file's wall time is its run loop's, as the file records it (no compilation)
            self.walls[stem] = (math.nan if r.wall_time is None else r.wall_time) if kept else r.elapsed
            if r.ok:
                self.results[stem] = RunResult(scene=r.case.load_scene(), file=read_run(r.file),
                                               wall_s=self.walls[stem])
            else:
                self.failures[stem] = r.message
            if kept:
                self.kept.add(stem)
            on_done()

        def hard_done(k: int, outcome: dict, kept: bool) -> None:
            stem = hard_runs[k].stem
            self.results[stem] = hard_cases.Outcome(**outcome)
            self.walls[stem] = float(outcome["wall_time"])
            if kept:
                self.kept.add(stem)
            on_done()

        cases.run_files(self.folder, scene_runs, arch=self.arch, fp=self.fp, default_jobs=1, label="validate",
                        on_result=scene_done)
        calls = [(r.stem, "taichi_sph.studies.hard_cases:case_outcome",
                  dict(name=r.case, dx=r.dx, arch=self.arch, keep_awake=self.keep_awake, fp=self.fp))
                 for r in hard_runs]

        def hard_failed(k: int, r: cluster.JobResult) -> dict | None:
            if r.status == "interrupted":  # stopped, not made: it runs again when validate does
                return None
            message = r.message or "no outcome written"
            return hard_cases.did_not_run(hard_runs[k].case, hard_runs[k].dx, message).__dict__

        cases.run_calls("validate", calls, self.folder, cpu=self.arch == "cpu", on_row=hard_done, failed=hard_failed)


def runs_of(checks: Sequence[Check]) -> list[RunSpec]:
    """Every run the checks read, once (two checks naming the same run share it), in their order."""
    runs: dict[str, RunSpec] = {}
    for c in checks:
        for k in c.cases:
            runs.setdefault(k.stem, k)
    return list(runs.values())


def evaluate(check: Check, runner: Runner) -> Row:
    row = Row(check)
    try:
        results = [runner.get(c) for c in check.cases]
        row.value = float(check.measure(*results))
        if not math.isfinite(row.value):
            raise ValueError("the measure is not finite")
        row.met = None if check.goal is None else bool(check.goal.met(row.value))
    except ValueError as exc:
        row.met, row.note = (False if check.goal is not None else None), str(exc)
    row.wall_s = sum(runner.walls.get(c.stem, 0.0) for c in check.cases)
    return row


def select(level: str, only: Sequence[str] = ()) -> list[Check]:
    """The checks of `level` in the registry's order; with `only`, those whose names match one
    of its patterns (fnmatch), in the order of the patterns (the registry's within one)."""
    chosen = [c for c in registry() if c.level == level]
    if not only:
        return chosen
    unmatched = [p for p in only if not any(fnmatch.fnmatchcase(c.name, p) for c in chosen)]
    if unmatched:
        raise UsageError(f"--only {unmatched[0]}: no {level} check matches; expected a name or pattern of "
                         f"`taichi-sph validate --list --level {level}`")
    ordered: list[Check] = []
    for pattern in only:
        ordered += [c for c in chosen if fnmatch.fnmatchcase(c.name, pattern) and c not in ordered]
    return ordered


# --------------------------------------------------------------------------- the stamp


def _commit() -> str:
    """`git describe --always --dirty` of the package's checkout, else the package version."""
    root = Path(__file__).resolve().parents[2]
    if (root / ".git").exists():
        try:
            done = subprocess.run(["git", "-C", str(root), "describe", "--always", "--dirty", "--tags"],
                                  capture_output=True, text=True, timeout=10)
            if done.returncode == 0 and done.stdout.strip():
                return done.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            pass
    return f"taichi-sph {__version__}"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def stamp(level: str, command: str) -> dict:
    started = backend.current()
    import taichi as ti
    return dict(date=datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"), commit=_commit(),
                cpu=_cpu_model(), cores=os.cpu_count(), virtual_machine=awake.on_virtual_machine(),
                backend=f"{started.arch} ({started.started}), f{started.fp}",
                taichi=".".join(str(v) for v in ti.__version__),
                level=level, command=command)


# --------------------------------------------------------------------------- output


def _value(row: Row) -> str:
    if not math.isfinite(row.value):
        return "n/a"
    return f"{row.value:.4g}" + (f" {row.check.unit}" if row.check.unit else "")


def markdown(rows: list[Row], info: dict, runs: list[dict]) -> str:
    met = sum(r.met is True for r in rows)
    judged = sum(r.met is not None for r in rows)
    unfinished = ([f"**Unfinished: {info['rows_done']} of the {info['rows_asked']} rows asked for.**", ""]
                  if not info.get("finished", True) else [])
    kept = sum(bool(r["kept"]) for r in runs)
    reused = f" ({kept} of its {len(runs)} runs read from an earlier validate's files, marked below)" if kept else ""
    lines = ["# Validation", "", *unfinished,
             f"`{info['command']}`: {info['date']}, commit {info['commit']}, {info['cpu']} ({info['cores']} cores"
             + (", a virtual machine" if info["virtual_machine"] else "") + f"), {info['backend']}, "
             f"Taichi {info['taichi']}; {info['wall_s']:.0f} s in all{reused}. **{met} of {judged} goals met.**", "",
             "Wall time: the runs a row reads, end to end with compilation (a run shared by rows counts in each).",
             ""]
    cells = [(r.check.name.replace("|", "\\|"), "-" if r.check.goal is None else str(r.check.goal), _value(r),
              r.result, f"{r.wall_s:.1f}", r.check.claim) for r in rows]
    lines += markdown_table(("check", "goal", "value", "result", "wall (s)", "claimed in"), cells)
    lines += ["", "## Runs", ""]
    lines += markdown_table(("run", "scene", "overrides", "wall (s)"),
                            [(r["run"], r["scene"], f"`{' '.join(r['overrides'])}`" if r["overrides"] else "-",
                              f"{r['wall_s']:.1f}" + (" (an earlier run's loop, kept)" if r["kept"] else ""))
                             for r in runs])
    return "\n".join(lines) + "\n"


def _runs_table(checks: list[Check], runner: Runner) -> list[dict]:
    return [dict(run=k.stem, scene=str(k.scene), overrides=k.overrides(), wall_s=runner.walls.get(k.stem, 0.0),
                 kept=k.stem in runner.kept, failed=runner.failures.get(k.stem)) for k in runs_of(checks)]


# --------------------------------------------------------------------------- command line


def add_parser(subparsers) -> None:
    q = subparsers.add_parser("validate", help="re-measure every analytic and experimental check the docs claim")
    q.add_argument("--level", default="quick", help="quick (coarse, minutes) or full (the docs' resolutions)")
    q.add_argument("--json", action="store_true", help="the rows and the stamp as JSON on stdout")
    q.add_argument("--out", metavar="DIR", help="write DIR/validation.md and DIR/validation.json")
    q.add_argument("--runs", metavar="DIR", help="keep the run files in DIR (default: a temporary directory, "
                                                  "removed at the end); a complete file there from an earlier "
                                                  "validate of the same scene, overrides, backend and version is "
                                                  "read instead of rerun (use a fresh DIR after changing the solver)")
    q.add_argument("--only", nargs="+", metavar="NAME", default=(),
                   help="only the checks whose names match these (shell patterns, e.g. 'piston*'), in this order")
    q.add_argument("--list", action="store_true", help="list the level's checks and their goals; run nothing")
    q.add_argument("--docs", metavar="ROOT",
                   help="then rewrite the generated blocks (<!-- validate: NAME -->) of ROOT/README.md and "
                        "ROOT/docs/*.md from the rows (studies/validate_docs.py)")
    q.add_argument("--from", dest="from_record", metavar="FILE",
                   help="run nothing: take the rows from FILE (a validation.json) for --docs")
    backend.add_options(q)
    awake.add_option(q)


def _command(args) -> str:
    """The command line that gave these rows, for the stamp."""
    words = ["taichi-sph validate", f"--level {args.level}"]
    if args.only:
        words.append("--only " + " ".join(f"'{p}'" for p in args.only))
    words += [f"--{k} {getattr(args, k)}" for k in ("out", "runs", "docs") if getattr(args, k)]
    words += [f"--arch {args.arch}"] if args.arch != "cpu" else []
    words += [f"--fp {args.fp}"] if args.fp != "32" else []
    return " ".join(words)


def _write_docs(root: str, document: dict, source: str) -> None:
    from taichi_sph.studies import validate_docs

    changed = validate_docs.update(root, validate_docs.Record(document, source))
    print(f"validate: the generated blocks under {root} from {source}: "
          + (", ".join(str(p) for p in changed) + " rewritten" if changed else "all up to date"), file=sys.stderr)


def _docs_from_record(args) -> int:
    """--from FILE --docs ROOT: the blocks rewritten from a record already made."""
    if not args.docs:
        raise UsageError(f"--from {args.from_record}: expected --docs ROOT too (--from only feeds the docs)")
    path = Path(args.from_record)
    try:
        document = json.loads(path.read_text())
        document["stamp"], document["rows"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise UsageError(f"--from {path}: expected a validation.json written by `taichi-sph validate --out` "
                         f"({exc})") from None
    _write_docs(args.docs, document, str(path))
    return 0


def cmd_validate(args) -> int:
    if args.from_record:
        return _docs_from_record(args)
    if args.level not in LEVELS:
        raise UsageError(f"--level {args.level}: expected one of {', '.join(LEVELS)}")
    if args.fp not in ("32", "64"):
        raise UsageError(f"--fp {args.fp}: expected 32 or 64")
    if args.arch not in backend.ARCHES:
        raise UsageError(f"--arch {args.arch}: unknown backend; expected one of {', '.join(backend.ARCHES)}")
    checks = select(args.level, args.only)
    if args.list:
        for c in checks:
            print(f"{c.name}  [{'recorded' if c.goal is None else c.goal}]  ({c.claim})")
        return 0
    if args.docs and not (Path(args.docs) / "README.md").is_file():  # before hours of runs, not after
        raise UsageError(f"--docs {args.docs}: no README.md there; expected the checkout whose docs to rewrite")
    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a directory")
    for c in checks:  # every scene validated before anything runs
        for k in c.cases:
            k.load_scene()
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    start = clock.perf_counter()
    # stdout is the table or the JSON alone: what Taichi prints as it starts goes to stderr
    with contextlib.redirect_stdout(sys.stderr), \
            tempfile.TemporaryDirectory(prefix="taichi-sph-validate-") as scratch:
        awake.start_backend(args.arch, int(args.fp), args.keep_awake)
        folder = Path(args.runs) if args.runs else Path(scratch)
        runner = Runner(folder, args.arch, int(args.fp), args.keep_awake)
        rows = []

        started = stamp(args.level, _command(args))  # the commit and the date the rows started from

        def record(finished: bool) -> tuple[dict, list[dict]]:
            """The stamp and the runs so far; written to --out after every row, so that a long
            full level that is stopped keeps the rows it made (the stamp says how many)."""
            info = dict(started, wall_s=clock.perf_counter() - start, rows_done=len(rows), rows_asked=len(checks),
                        finished=finished)
            runs = _runs_table([r.check for r in rows], runner)
            if out is not None:
                (out / "validation.md").write_text(markdown(rows, info, runs))
                document = dict(stamp=info, rows=[r.as_dict() for r in rows], runs=runs)
                (out / "validation.json").write_text(json.dumps(document, indent=1, default=float) + "\n")
            return info, runs

        def evaluate_ready() -> None:
            """The rows whose runs are all made, in order: each printed, and the record rewritten."""
            while len(rows) < len(checks) and all(runner.done(k) for k in checks[len(rows)].cases):
                c = checks[len(rows)]
                rows.append(evaluate(c, runner))
                r = rows[-1]
                print(f"validate: {c.name}: {_value(r)} [{c.goal if c.goal is not None else 'recorded'}] "
                      f"{r.result} ({r.wall_s:.1f} s)", file=sys.stderr, flush=True)
                if out is not None:
                    record(finished=False)

        try:
            evaluate_ready()
            runner.run(runs_of(checks), on_done=evaluate_ready)
        except KeyboardInterrupt:  # Ctrl-C or SIGTERM while a case ran, or in a measure
            print(f"validate: interrupted after {len(rows)} of {len(checks)} rows"
                  + (f"; {out / 'validation.md'} holds them" if out is not None and rows else ""),
                  file=sys.stderr)
            return EXIT_INTERRUPTED
        info, runs = record(finished=True)
    document = dict(stamp=info, rows=[r.as_dict() for r in rows], runs=runs)
    if args.docs:
        _write_docs(args.docs, json.loads(json.dumps(document, default=float)), "this run's rows")
    if args.json:
        print(json.dumps(document, indent=1, default=float))
    else:
        print(markdown(rows, info, runs), end="")
    missed = [r for r in rows if r.met is False]
    if missed:
        print(f"validate: {len(missed)} of {sum(r.met is not None for r in rows)} goals missed: "
              + "; ".join(r.check.name for r in missed), file=sys.stderr)
    return 1 if missed else 0

