"""--scheduler local without Dask (`pip install taichi-sph`, no cluster extra): sweep, study and
hard-cases run their cases in a pool of local processes (platform/cluster.py: LocalPool) through
the run_job of the Dask path, so the files and the sweep.json rows are the same; a running
scheduler's address, SLURM and PBS still refuse, naming the extra.

Dask is made unimportable in a subprocess by a finder on sys.meta_path that refuses it (as where
it is not installed), and in this process by a None in sys.modules (`import distributed` then
raises ImportError). The sweep is two coarse plate2d cases (dx = 0.04, a fraction of a
millisecond) that differ only in time.end, so they share one set of compiled kernels: about
30 s with a cold kernel cache and 10 s with a warm one, so the two sweep tests are left out of
the quick tier; the rest take seconds.
"""

import io
import json
import subprocess
import sys

import h5py
import pytest
from conftest import ROOT, WITHOUT_DASK

from taichi_sph import cli
from taichi_sph.platform import cluster
from taichi_sph.studies.study_report import spread

SWEEP = ("--grid", "time.end=0.0002,0.0004", "--set", "resolution.dx=0.04", "--jobs", "2")
NAMES = ["plate2d_time.end=0.0002", "plate2d_time.end=0.0004"]
VOLATILE = ("wall_time", "elapsed", "worker")  # a run's times, and the Dask worker's address ('' in the pool)


def sweep(out, dask: bool) -> subprocess.CompletedProcess:
    """`taichi-sph sweep OUT` of the two cases, with Dask importable or not."""
    how = ["-m", "taichi_sph"] if dask else ["-c", WITHOUT_DASK]
    return subprocess.run([sys.executable, *how, "sweep", str(out), *SWEEP], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def files(folder) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())


def rows(folder) -> list[dict]:
    """sweep.json's rows, the folder's path taken out and the volatile fields left out."""
    return [{k: v.replace(str(folder), "OUT") if isinstance(v, str) else v for k, v in row.items() if k not in VOLATILE}
            for row in json.loads((folder / "sweep.json").read_text())]


@pytest.fixture(scope="module")
def pooled(tmp_path_factory):
    """The sweep run without Dask: its folder and the finished process."""
    out = tmp_path_factory.mktemp("pool")
    return out, sweep(out, dask=False)


def test_without_dask_a_local_sweep_runs_in_a_pool_to_complete_files(pooled):
    out, done = pooled
    assert done.returncode == 0, done.stderr
    assert "sweep: 2 cases on a pool of 2 local processes at a time" in done.stderr
    assert "Dask is not installed" in done.stderr
    assert files(out) == sorted([f"{n}{suffix}" for n in NAMES for suffix in (".h5", ".log", ".xdmf")]
                                + ["sweep.json"])
    record = json.loads((out / "sweep.json").read_text())
    assert [(r["case"], r["status"], r["returncode"], r["worker"]) for r in record] == [(n, "complete", 0, "")
                                                                                      for n in NAMES]
    for name, end in zip(NAMES, (0.0002, 0.0004)):
        with h5py.File(out / f"{name}.h5", "r") as f:
            assert f.attrs["status"] == "complete" and f["scene"].attrs["time.end"] == pytest.approx(end)


def test_the_pool_writes_the_files_and_rows_that_dask_does(pooled, tmp_path):
    pytest.importorskip("distributed")
    out, _ = pooled
    done = sweep(tmp_path, dask=True)
    assert done.returncode == 0, done.stderr
    assert "on a local cluster of 2 workers" in done.stderr
    assert files(tmp_path) == files(out)
    assert rows(tmp_path) == rows(out)


@pytest.mark.quick
def test_without_dask_the_called_cases_of_study_and_hard_cases_run_in_the_pool(tmp_path, monkeypatch):
    """study and hard-cases submit call_jobs: each in its own process, its result kept as JSON;
    a case that fails is a failed result, and the others complete."""
    monkeypatch.setitem(sys.modules, "distributed", None)
    inputs = [{"values_by_dx": {"0.02": 1.0 + k, "0.01": 1.5}} for k in range(3)]
    jobs = [cluster.call_job(f"c{k}", "taichi_sph.studies.study_report:spread", kw, tmp_path, cpu=False)
            for k, kw in enumerate(inputs)]
    jobs.insert(1, cluster.call_job("broken", "taichi_sph.studies.nowhere:spread", {}, tmp_path, cpu=False))
    ended = []
    with cluster.session("local", 2) as run:
        assert isinstance(run.client, cluster.LocalPool) and run.dashboard == ""
        assert run.description.startswith("a pool of 2 local processes at a time")
        results = cluster.run_jobs(run.client, jobs, cluster.Progress("study", len(jobs), stream=io.StringIO()),
                                   on_result=lambda k, result: ended.append(k))
    assert sorted(ended) == [0, 1, 2, 3]
    assert [(r.name, r.status) for r in results] == [("c0", "complete"), ("broken", "failed"), ("c1", "complete"),
                                                     ("c2", "complete")]
    assert "No module named 'taichi_sph.studies.nowhere'" in results[1].message
    for job, kw in zip([jobs[0], *jobs[2:]], inputs):
        assert cluster.stored_result(tmp_path / f"{job.name}.json", kw) == json.loads(json.dumps(spread(
            kw["values_by_dx"])))
    assert not list((tmp_path / cluster.PARTIAL).iterdir())


@pytest.mark.quick
@pytest.mark.parametrize("scheduler", ["tcp://127.0.0.1:8786", "slurm", "pbs"])
@pytest.mark.parametrize("command", [["sweep", "{out}", "--grid", "time.end=0.001"], ["study", "{out}"],
                                     ["hard-cases", "--out", "{out}"]])
def test_without_dask_a_scheduler_address_slurm_and_pbs_name_the_extra(command, scheduler, tmp_path, monkeypatch,
                                                                        capsys):
    """Only --scheduler local runs without Dask: the others exit 2 with one line naming the
    extra, before any case or file is made."""
    monkeypatch.setitem(sys.modules, "distributed", None)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_status:
        cli.main([a.format(out=out) for a in command] + ["--scheduler", scheduler])
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_status.value.code == 2 and len(err) == 1, err
    assert 'pip install "taichi-sph[cluster]"' in err[0] and "distributed is not installed" in err[0]
    assert not out.exists() or not any(out.iterdir())
