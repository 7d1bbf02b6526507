"""The one case type of the study commands: a scene, the overrides on it, and its name.

Every study runs cases: the sweep a plate speed x aeration matrix (sweep.Case) or a grid of
scene keys (sweep.GridCase), the study a set of spacings and smoothing ratios
(study.CaseSpec), the hard cases a list of fixed scene variants (hard_cases.HardCase). Each of
those is a `Case`: it keeps its own parameters and says how they make

- `scene`: a shipped scene's name or a .toml path (config.catalogue.resolve);
- `overrides()`: KEY=VALUE strings as `taichi-sph run --set` takes them, in order (a later
  one wins);
- `name`: the case's label in tables and printed lines.

What follows from those three is written here once: the scene file, the validated Scene
with further overrides, and the stem of the case's files.

And the one way of running a set of cases (on Dask or the local pool, studies/cluster.py):
run_set runs cluster.Jobs with the progress line, run_calls runs functions of the package
each in a process of its own and keeps what they return (folder/<name>.json), taking what an
earlier run kept with the same inputs. The sweep's cases write run files (sweep.py decides
which to skip or resume and hands run_set the rest); the study's and the hard cases' return
rows (run_calls).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from taichi_sph.config import catalogue
from taichi_sph.config import scene as scene_mod
from taichi_sph.studies import cluster

__all__ = ["Case", "run_set", "run_calls"]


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
    called in this thread as each ends. The one way sweep, study and hard-cases run their cases."""
    if not jobs:
        return []
    progress = cluster.Progress(label, len(jobs))
    with cluster.session(scheduler, cluster.workers_for(scheduler, workers, len(jobs), default_workers),
                         cluster_config) as run:
        cluster.announce(progress, run, len(jobs))
        return cluster.run_jobs(run.client, jobs, progress, one_case_per_worker=run.one_case_per_worker,
                                on_result=on_result)


def run_calls(label: str, calls: Sequence[tuple[str, str, dict]], folder: Path, *, redo: bool = False,
              cpu: bool = True, failed: Callable[[int, str], dict],
              on_row: Callable[[int, dict, bool], None] | None = None, **where) -> list[dict]:
    """Run each (name, "module:function", kwargs) of `calls` in a process of its own
    (cluster.call_job), its result kept in folder/<name>.json with its log beside it; the
    results in order. A result kept there from an earlier call with the same kwargs is taken as
    it is (unless redo); a call that fails gives failed(index, message). on_row(index, result,
    kept) is called as each is found (kept True) or made. `where`: run_set's scheduler, workers,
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
        stored = cluster.stored_result(Path(job.final), kwargs) if result.ok else None
        add(k, stored if stored is not None else failed(k, result.message or "no result written"), False)

    run_set(label, [job for _, job, _ in todo], on_result=ended, **where)
    return rows
