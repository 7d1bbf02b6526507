"""The one case type of the study commands, and the one way of running a set of them.

Every study runs cases: the sweep a plate speed x aeration matrix (sweep.Case) or a grid of
scene keys (sweep.GridCase), the study a set of spacings and smoothing ratios
(study.CaseSpec), the hard cases a list of fixed scene variants (hard_cases.HardCase),
validate the runs its rows read (validate_checks.SceneRun). Each of those is a `Case`: it
keeps its own parameters and says how they make

- `scene`: a shipped scene's name or a .toml path (config.catalogue.resolve);
- `overrides()`: KEY=VALUE strings as `taichi-sph run --set` takes them, in order (a later
  one wins);
- `name`: the case's label in tables and printed lines.

What follows from those three is written here once: the scene file, the validated Scene
with further overrides, and the stem of the case's files.

A set of cases runs on Dask or the local pool (platform/cluster.py), each case in a process of
its own, `run_set` giving them the progress line. Two kinds of case are run that way:

- run files (run_files; sweep, validate): each case a `taichi-sph run` into OUT/<stem>.h5. A
  file that already holds a complete run of the case's scene (file_state: the same text and
  resolved values, backend and version) is kept, a resumable one is resumed, any other is run
  again; a case writes OUT/partial/<stem>.h5 and it is moved to OUT/<stem>.h5 only when
  complete (a failed case's file to OUT/failed/), with its log beside it (<stem>.log);
- calls (run_calls; study, hard-cases): each case a function of the package whose result is
  kept in OUT/<name>.json with its inputs, and taken again by a later run with the same inputs.

Unless redo, what an earlier run left complete is taken as it is, so an interrupted set is
finished by running it again.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from taichi_sph.config import catalogue
from taichi_sph.config import scene as scene_mod
from taichi_sph.errors import OutputError, SceneError, UsageError
from taichi_sph.io.hdf5 import differing_scene_values, read_run
from taichi_sph.platform import awake, backend, cluster
from taichi_sph.version import __version__

__all__ = ["Case", "CaseResult", "run_set", "run_files", "run_calls", "case_command", "file_state", "number_list",
           "add_options", "check_options"]

XDMF = (".xdmf",)  # a run's ParaView index, written beside its HDF5 file (io/hdf5.py), moved with it


class Case:
    """One run of a study: `scene` with `overrides()`, labelled `name` (see the module)."""

    scene: str | Path
    name: str

    def overrides(self) -> list[str]:
        """The case's KEY=VALUE overrides, in the order they apply."""
        raise NotImplementedError(f"{type(self).__name__} does not say its overrides")

    @property
    def stem(self) -> str:
        """The stem of the case's files (its run file, its log): the case's name."""
        return self.name

    def scene_path(self) -> Path:
        """The scene file (a shipped scene found by name, or the path as given)."""
        return catalogue.resolve(self.scene)

    def load_scene(self, extra: Sequence[str] = ()) -> scene_mod.Scene:
        """The validated scene: the case's overrides, then `extra`; raises SceneError naming the key."""
        return scene_mod.load(self.scene_path(), [*self.overrides(), *extra])


# --------------------------------------------------------------------------- running a set of them


def run_set(label: str, jobs: Sequence[cluster.Job], *, scheduler: str = "local", workers: int | None = None,
            default_workers: int = 1, cluster_config: str | Path | None = None,
            on_result: Callable[[int, cluster.JobResult], None] | None = None) -> list[cluster.JobResult]:
    """Run `jobs` on `scheduler` (cluster.session: local, an address, slurm or pbs with
    cluster_config), `workers` at a time (None: default_workers; on slurm / pbs a worker per
    job), with the progress line `label`; their results in order. on_result(index, result) is
    called in this thread as each ends. The one way sweep, study, hard-cases and validate run
    their cases."""
    if not jobs:
        return []
    progress = cluster.Progress(label, len(jobs))
    with cluster.session(scheduler, cluster.workers_for(scheduler, workers, len(jobs), default_workers),
                         cluster_config) as run:
        progress.say(f"{label}: {len(jobs)} case{'s' * (len(jobs) != 1)} on {run.description}", progress=True)
        if run.dashboard:
            progress.say(f"{label}: Dask dashboard at {run.dashboard}", progress=True)
        return cluster.run_jobs(run.client, jobs, progress, one_case_per_worker=run.one_case_per_worker,
                                on_result=on_result)


# --------------------------------------------------------------------------- run files


@dataclass(frozen=True)
class CaseResult:
    """What became of one case.

    status: 'complete' (ran now), 'skipped' (already complete), 'failed', or 'not run'
    (the set was interrupted first). file: the case's file under its final name (there only
    when complete). wall_time is the run loop's time as the file records it (s, None when the
    file has none); elapsed the subprocess's wall-clock time (s, 0 when skipped). message: for a
    failed case the exit status and the reason (a blow-up's from its file, else the last line of
    its error output); otherwise notes such as a rerun of a stale file. step: where a blow-up
    happened. kept: where the file of a case that did not complete is (failed/<name>.h5, or
    partial/<name>.h5 to resume). worker, host, kernel_cache: where it ran, and the kernel cache
    it used.
    """

    case: Case
    file: Path
    status: str
    wall_time: float | None = None
    elapsed: float = 0.0
    returncode: int | None = None
    message: str = ""
    log: Path | None = None
    step: int | None = None
    kept: Path | None = None
    worker: str = ""
    host: str = ""
    kernel_cache: str = ""

    @property
    def ok(self) -> bool:
        return self.status in ("complete", "skipped")

    def record(self) -> dict:
        """The case as the set's record (sweep.json) lists it."""
        out = {k: v for k, v in asdict(self).items() if k != "case"}
        out = {k: (str(v) if isinstance(v, Path) else v) for k, v in out.items()}
        return dict(case=self.case.name, overrides=self.case.overrides(), **out)


def case_command(case: Case, out: Path, extra_overrides: Sequence[str] = (),
                 arch: str = "cpu", fp: int | str = 32) -> list[str]:
    """The `taichi-sph run` command line of one case (the case's overrides first)."""
    sets = [item for o in (*case.overrides(), *extra_overrides) for item in ("--set", o)]
    return [sys.executable, "-m", "taichi_sph", "run", str(case.scene), *sets, "--arch", str(arch),
            "--fp", str(fp), "--out", str(out), "--force", "--quiet"]


def file_state(path: Path, scene: scene_mod.Scene | None, arch: str, fp: int | str) -> tuple[str, str]:
    """('complete' | 'interrupted', '') when `path` holds a complete (or resumable) run of
    `scene` (the same scene text and resolved values, io.hdf5.differing_scene_values) on this
    backend by this version; otherwise ('missing' | 'incomplete' | 'stale', why). scene None:
    the case's scene does not load, so no file is its run."""
    if not path.exists():
        return "missing", ""
    try:
        f = read_run(path)
    except (OutputError, OSError, KeyError) as exc:  # not a run file, or one cut short
        return "incomplete", f"unreadable ({exc})"
    status = str(f.attrs.get("status", ""))
    if status not in ("complete", "interrupted"):
        return "incomplete", f"status {status!r}"
    if scene is None:
        return "stale", "rerun: the case's scene does not load"
    stale = differing_scene_values(f.scene_values, scene)
    if f.scene_text != scene.text:
        stale.append("the scene text")
    backend = (str(f.attrs.get("arch", "")), str(f.attrs.get("fp", "")))
    if backend != (str(arch), str(fp)):
        stale.append(f"backend {backend[0]}/fp{backend[1]}")
    if f.attrs.get("version") != __version__:
        stale.append(f"version {f.attrs.get('version')}")
    if stale:
        return "stale", "rerun: the file differs in " + ", ".join(stale)
    return status, ""


def _file_attrs(path: Path | None) -> dict:
    try:
        return read_run(path).attrs if path is not None else {}
    except (OutputError, OSError, KeyError):
        return {}


def _recorded_wall_time(path: Path | None) -> float | None:
    value = _file_attrs(path).get("wall_time")
    return None if value is None else float(value)


def _failure(path: Path | None) -> tuple[str, int | None]:
    """(reason, step) a blown-up run's file records; ('', None) when it records none."""
    attrs = _file_attrs(path)
    status, step = str(attrs.get("status", "")), attrs.get("failure_step")
    reason = status.removeprefix("failed: ") if status.startswith("failed: ") else ""
    return reason, (None if step is None or not reason else int(step))


def _plan(case: Case, out_dir: Path, extra_overrides: Sequence[str], redo: bool, arch: str,
          fp: int | str) -> CaseResult | tuple[cluster.Job, str]:
    """A kept case's result, or the job that runs the case and a note for its result.
    Leaves nothing under the final name that is not a complete run of the case."""
    final = out_dir / f"{case.stem}.h5"
    partial = cluster.partial_path(final)
    try:
        scene = case.load_scene(extra_overrides)
    except SceneError:  # refused: its run fails and says why
        scene = None
    state, why = file_state(final, scene, arch, fp)
    if state == "complete" and not redo:
        return CaseResult(case, final, "skipped", wall_time=_recorded_wall_time(final), message="already complete")
    if state == "interrupted":
        # an interrupted file under the final name, from a sweep before files were moved when complete
        cluster.move(final, partial, XDMF)
    elif state in ("stale", "incomplete"):
        final.unlink()
    if not redo and file_state(partial, scene, arch, fp)[0] == "interrupted":
        # The file holds a checkpoint of this very case: continue it rather than start over.
        argv = ("-m", "taichi_sph", "run", "--resume", str(partial), "--quiet")
        note = "resumed from its checkpoint"
    else:
        argv = tuple(case_command(case, partial, extra_overrides, arch, fp)[1:])
        note = why if state == "stale" else ""
    return cluster.Job(case.stem, argv, str(out_dir / f"{case.stem}.log"), str(final), XDMF, cpu=arch == "cpu"), note


def _case_result(case: Case, job: cluster.Job, result: cluster.JobResult, note: str, label: str) -> CaseResult:
    final = Path(job.final)
    where = dict(worker=result.worker, host=result.host, kernel_cache=result.kernel_cache)
    if result.ok:
        return CaseResult(case, final, "complete", wall_time=_recorded_wall_time(final), elapsed=result.elapsed,
                          returncode=0, message=note, log=Path(job.log), **where)
    kept = Path(result.file) if result.file else None
    reason, step = _failure(kept)
    message = result.message
    if reason:  # a blow-up: the file's reason, not the line that points at the file
        message = f"{cluster.exit_description(result.returncode)}: {reason}"
    if result.status == "interrupted":
        message += f" (resumable: run the {label} again)"
    return CaseResult(case, final, "failed", wall_time=_recorded_wall_time(kept), elapsed=result.elapsed,
                      returncode=result.returncode, message=message,
                      log=Path(job.log) if Path(job.log).exists() else None, step=step, kept=kept, **where)


def _write_record(path: Path, results: Sequence[CaseResult | None]) -> None:
    partial = path.with_name(path.name + ".tmp")
    partial.write_text(json.dumps([r.record() for r in results if r is not None], indent=1, default=float) + "\n")
    os.replace(partial, path)


def run_files(out_dir: str | Path, case_list: Sequence[Case], *, extra_overrides: Sequence[str] = (),
              redo: bool = False, arch: str = "cpu", fp: int | str = 32, scheduler: str = "local",
              jobs: int | None = None, default_jobs: int | None = None, cluster_config: str | Path | None = None,
              on_result: Callable[[CaseResult], None] | None = None, label: str = "sweep",
              record: str | None = None) -> list[CaseResult]:
    """Run `case_list` into out_dir as run files (see the module) on `scheduler`, `jobs` at a
    time (default: default_jobs, else the CPUs here; never more than the cases to run); one
    CaseResult per case, in order. on_result is called in this thread as each case ends (kept
    ones first). A failed case does not stop the others; the progress goes to stderr;
    out_dir/`record` (if given) lists every case's result, rewritten as each ends.
    """
    if jobs is not None and jobs < 1:
        raise ValueError(f"jobs = {jobs}: expected at least 1")
    cluster.scheduler_kind(scheduler)  # a bad --scheduler before any file is touched
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [c.stem for c in case_list]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"two cases are named {twice[0]}: their files would overwrite each other")
    results: list[CaseResult | None] = [None] * len(case_list)

    def done(k: int, result: CaseResult) -> None:
        results[k] = result
        if record is not None:
            _write_record(out_dir / record, results)
        if on_result is not None:
            on_result(result)

    todo: list[tuple[int, cluster.Job, str]] = []
    for k, case in enumerate(case_list):
        planned = _plan(case, out_dir, extra_overrides, redo, arch, fp)
        if isinstance(planned, CaseResult):
            done(k, planned)
        else:
            todo.append((k, *planned))
    if record is not None:
        _write_record(out_dir / record, results)

    def ended(i: int, outcome: cluster.JobResult) -> None:
        k, job, note = todo[i]
        done(k, _case_result(case_list[k], job, outcome, note, label))

    run_set(label, [job for _, job, _ in todo], scheduler=scheduler, workers=jobs,
            default_workers=default_jobs or os.cpu_count() or 1, cluster_config=cluster_config, on_result=ended)
    return results


# --------------------------------------------------------------------------- calls


def run_calls(label: str, calls: Sequence[tuple[str, str, dict]], folder: Path, *, redo: bool = False,
              cpu: bool = True, failed: Callable[[int, cluster.JobResult], dict | None],
              on_row: Callable[[int, dict, bool], None] | None = None, **where) -> list[dict | None]:
    """Run each (name, "module:function", kwargs) of `calls` in a process of its own
    (cluster.call_job), its result kept in folder/<name>.json with its log beside it; the
    results in order. A result kept there from an earlier call with the same kwargs is taken as
    it is (unless redo); a call that returns none (it failed, or was interrupted) gives
    failed(index, its JobResult), None for no result at all. on_row(index, result, kept) is
    called as each is found (kept True) or made. `where`: run_set's scheduler, workers,
    default_workers and cluster_config."""
    folder.mkdir(parents=True, exist_ok=True)
    rows: list[dict | None] = [None] * len(calls)
    todo: list[tuple[int, cluster.Job, dict]] = []

    def add(k: int, row: dict, kept: bool) -> None:
        rows[k] = row
        if on_row is not None:
            on_row(k, row, kept)

    for k, (name, target, kwargs) in enumerate(calls):
        job = cluster.call_job(name, target, kwargs, folder, cpu=cpu)
        stored = None if redo else cluster.stored_result(Path(job.final), kwargs)
        if stored is not None:
            add(k, stored, True)
        else:
            todo.append((k, job, kwargs))

    def ended(i: int, result: cluster.JobResult) -> None:
        k, job, kwargs = todo[i]
        row = cluster.stored_result(Path(job.final), kwargs) if result.ok else None
        row = row if row is not None else failed(k, result)
        if row is not None:
            add(k, row, False)

    run_set(label, [job for _, job, _ in todo], on_result=ended, **where)
    return rows


# --------------------------------------------------------------------------- the options they share


def add_options(q, jobs_default: str, redo: str, fp: bool = True, keep_awake: bool = True) -> None:
    """The options of a command that runs a set of cases: --arch (and --fp), --redo (rerun the
    cases whose `redo`), --jobs, --scheduler and --cluster-config (cluster.add_options; jobs_default
    in words) and --keep-awake."""
    backend.add_options(q, fp)
    q.add_argument("--redo", action="store_true", help=f"rerun cases whose {redo}")
    cluster.add_options(q, jobs_default)
    if keep_awake:
        awake.add_option(q)


def check_options(args) -> None:
    """UsageError for a bad --fp, --arch, --keep-awake, --jobs, --scheduler or --cluster-config,
    before anything runs (a command without --fp or --keep-awake skips its check)."""
    if hasattr(args, "fp"):
        backend.parse_fp(args.fp)
    backend.check_arch(args.arch)
    if hasattr(args, "keep_awake"):
        awake.check_mode(args.keep_awake)
    cluster.check_options(args)


def number_list(option: str, text: str, example: str, positive: bool = False) -> list[float]:
    """'4,5,7' -> [4.0, 5.0, 7.0], the numbers a study's option lists; UsageError naming the
    option, its text and what was expected (e.g. `example`)."""
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        values = []
    if not values or not all(math.isfinite(v) for v in values):
        raise UsageError(f"{option} {text}: expected numbers separated by commas, e.g. {example}")
    if positive and any(v <= 0 for v in values):
        raise UsageError(f"{option} {text}: expected positive values")
    return values
