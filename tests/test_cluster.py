"""The studies on Dask (taichi_sph/platform/cluster.py) and the sweep's grid on it.

Coarse plate2d cases (dx = 0.04, a millisecond or two of the impact) on a local cluster of two
workers: a 4-case grid runs to complete files, a worker killed mid-case (SIGKILL) loses no case,
a case that blows up is recorded with its reason and step while the others complete, a bad
scheduler address is one line and exit 2, and the SLURM / PBS job script carries the cluster
file's options. The grid cases differ only in time.end and output.frame_every, which no kernel
depends on, so all of them share one set of compiled kernels (the kernel cache).
"""

import io
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from types import SimpleNamespace

import h5py
import psutil
import pytest
from conftest import ROOT

from taichi_sph.errors import UsageError
from taichi_sph.platform import cluster
from taichi_sph.studies import sweep

COARSE = ["resolution.dx=0.04"]
GRID = ["time.end=0.001,0.0012", "output.frame_every=0.0005,0"]
NAMES = ["plate2d_time.end=0.001_output.frame_every=0.0005", "plate2d_time.end=0.001_output.frame_every=0",
         "plate2d_time.end=0.0012_output.frame_every=0.0005", "plate2d_time.end=0.0012_output.frame_every=0"]


def check_complete(path, end):
    """A complete run file: status complete, the grid's values, a probe row per step and the last
    frame at the end time."""
    with h5py.File(path, "r") as f:
        assert f.attrs["status"] == "complete"
        assert f["scene"].attrs["time.end"] == pytest.approx(end)
        assert f["scene"].attrs["resolution.dx"] == pytest.approx(0.04)
        assert len(f["probes/time"]) == int(f.attrs["steps"]) > 0
        assert f["frames"][sorted(f["frames"])[-1]].attrs["time"] >= end


def cli(*args, env=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "taichi_sph", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, **(env or {})})


# --------------------------------------------------------------------------- running cases


def test_a_local_cluster_runs_a_grid_to_complete_files_and_a_rerun_skips_them(tmp_path):
    seen = []
    results = sweep.run_grid(tmp_path, GRID, jobs=2, extra_overrides=COARSE, on_result=seen.append)
    assert [r.case.name for r in results] == NAMES and len(seen) == 4
    assert [r.status for r in results] == ["complete"] * 4
    for r in results:
        assert r.file == tmp_path / f"{r.case.name}.h5"
        check_complete(r.file, float(r.case.values[0][1]))
        # written in partial/, moved when complete, with its ParaView index pointing at it
        assert f"--out {tmp_path / 'partial' / r.file.name}" in r.log.read_text().splitlines()[0]
        assert f">{r.file.name}:/frames/" in r.file.with_suffix(".xdmf").read_text()
        assert r.kernel_cache == cluster.kernel_cache_dir()  # every case the one cache of this machine
    assert not list((tmp_path / "partial").iterdir())
    with h5py.File(results[0].file, "r") as f:  # the 0.5 ms frames of the first case: 0, 0.5, 1 ms
        assert len(f["frames"]) == 3
    record = json.loads((tmp_path / sweep.RECORD).read_text())
    assert [(r["case"], r["status"], r["returncode"]) for r in record] == [(n, "complete", 0) for n in NAMES]

    stamps = [r.file.stat().st_mtime_ns for r in results]
    start = time.perf_counter()
    again = sweep.run_grid(tmp_path, GRID, jobs=2, extra_overrides=COARSE)
    assert [r.status for r in again] == ["skipped"] * 4
    assert [r.file.stat().st_mtime_ns for r in results] == stamps
    assert time.perf_counter() - start < 10  # no cluster started for nothing to run


def test_a_worker_killed_mid_case_loses_no_case(tmp_path):
    from distributed import Client, LocalCluster

    local = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, resources={cluster.RESOURCE: 1},
                         memory_limit=0, dashboard_address=":0", silence_logs=logging.ERROR)
    with local, Client(local) as client:
        pids = client.run(os.getpid)  # worker address -> process id
        grid = ["time.end=0.003,0.0032"]
        out: dict = {}
        runner = threading.Thread(target=lambda: out.update(results=sweep.run_grid(
            tmp_path, grid, extra_overrides=COARSE, scheduler=local.scheduler_address)))
        runner.start()
        # both workers are running a case once both cases' files are being written
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob("partial/*.h5"))) < 2:
            assert time.monotonic() < deadline and runner.is_alive(), "the cases did not start"
            time.sleep(0.05)
        victim, pid = sorted(pids.items())[0]
        cases_of_victim = psutil.Process(pid).children(recursive=True)
        os.kill(pid, signal.SIGKILL)
        runner.join(timeout=240)
        assert not runner.is_alive()
    # the killed worker's case died with it (no second writer of its file), and was run again elsewhere
    assert cases_of_victim and not any(p.is_running() and p.status() != psutil.STATUS_ZOMBIE
                                       for p in cases_of_victim)
    results = out["results"]
    assert [r.status for r in results] == ["complete", "complete"]
    assert victim not in {r.worker for r in results}
    for r, end in zip(results, (0.003, 0.0032)):
        check_complete(r.file, end)


def test_a_blown_up_case_is_recorded_and_the_others_complete(tmp_path):
    # |rho/rho0 - 1| <= 1 % is broken at the impact (20 bar is 1.6 % of rho0 c0^2)
    proc = cli("sweep", str(tmp_path), "--grid", "limits.max_density_deviation=0.3,0.01", "--set", "time.end=0.001",
               *[a for o in COARSE for a in ("--set", o)])
    assert proc.returncode == 1, proc.stderr
    good, bad = (f"plate2d_limits.max_density_deviation={v}.h5" for v in ("0.3", "0.01"))
    assert f"1 of 2 cases complete in {tmp_path}; 1 failed: {bad}" in proc.stdout
    check_complete(tmp_path / good, 0.001)
    assert not (tmp_path / bad).exists()  # no file under the final name of a case that did not complete
    (failed,) = [r for r in json.loads((tmp_path / sweep.RECORD).read_text()) if r["status"] == "failed"]
    assert failed["returncode"] == 3 and "limits.max_density_deviation" in failed["message"]
    with h5py.File(tmp_path / "failed" / bad, "r") as f:  # kept, with what it had written and why it stopped
        assert f.attrs["status"].startswith("failed: blow-up at step")
        assert failed["step"] == int(f.attrs["failure_step"]) and failed["step"] > 0
        assert f["probes/time"][-1] < 0.001
    assert failed["kept"] == str(tmp_path / "failed" / bad)
    assert f"{bad}: failed" in proc.stdout and f"at step {failed['step']}" in proc.stdout
    # the progress lines, on a pipe: one per change, ending with both cases accounted for
    assert "sweep: 1 of 2 done, 0 running, 1 failed, 0 waiting" in proc.stderr
    assert "sweep: Dask dashboard at http://" in proc.stderr


def test_a_bad_scheduler_address_is_one_line_and_exit_2(tmp_path):
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    proc = cli("sweep", str(tmp_path), "--grid", "time.end=0.001", "--scheduler", address,
               env={"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"})
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"taichi-sph: error: --scheduler {address}: no Dask scheduler answered")
    assert not list(tmp_path.glob("*.h5"))
    proc = cli("sweep", str(tmp_path), "--scheduler", "nowhere")
    assert proc.returncode == 2 and proc.stderr.strip() == (
        "taichi-sph: error: --scheduler nowhere: expected local, slurm, pbs or a Dask scheduler address such as "
        "tcp://HOST:8786")


# --------------------------------------------------------------------------- SLURM and PBS


CLUSTER_TOML = """
queue = "short"
account = "sph-project"
cores = 4
memory = "8GB"
walltime = "01:30:00"
job_script_prologue = ["source /opt/venvs/taichi-sph/bin/activate"]
"""


@pytest.mark.quick
def test_the_jobqueue_script_carries_the_configured_options(tmp_path):
    config = tmp_path / "cluster.toml"
    config.write_text(CLUSTER_TOML)
    slurm = cluster.jobqueue_cluster("slurm", config)
    try:
        script = slurm.job_script()
    finally:
        slurm.close()
    for line in ("#SBATCH -p short", "#SBATCH -A sph-project", "#SBATCH --cpus-per-task=4", "#SBATCH --mem=8G",
                 "#SBATCH -t 01:30:00", "source /opt/venvs/taichi-sph/bin/activate"):
        assert line in script.splitlines()
    worker = script.strip().splitlines()[-1]
    assert "--nthreads 4" in worker and "--resources case=1" in worker  # one case at a time on the 4 cores
    pbs = cluster.jobqueue_cluster("pbs", config)
    try:
        script = pbs.job_script()
    finally:
        pbs.close()
    assert "#PBS -q short" in script and "#PBS -l walltime=01:30:00" in script and "ncpus=4" in script
    # two workers a job: the cores shared between them, each running one case at a time
    two = cluster.jobqueue_cluster("slurm", {**cluster.load_cluster_config(config), "processes": 2})
    try:
        worker = two.job_script().strip().splitlines()[-1]
    finally:
        two.close()
    assert "--nthreads 2" in worker and "--nworkers 2" in worker and "--resources case=1" in worker


@pytest.mark.quick
@pytest.mark.parametrize("text,expected", [
    ("cores = 4\nmemory = '8GB'\nqueu = 'short'\n", "unknown key 'queu'"),
    ("cores = 'four'\nmemory = '8GB'\n", "cores = 'four': expected a whole number"),
    ("cores = 4\n", "memory missing"),
    ("cores = 4\nmemory = '8GB'\nprocesses = 3\n", "cores = 4 is not a multiple of processes = 3"),
    ("cores = 4\nmemory = 8\n", "memory = 8: expected a string"),
])
def test_a_bad_cluster_file_names_the_key(tmp_path, text, expected):
    config = tmp_path / "cluster.toml"
    config.write_text(text)
    with pytest.raises(UsageError, match=f"--cluster-config {config}: .*"):
        cluster.load_cluster_config(config)
    with pytest.raises(UsageError) as exc:
        cluster.load_cluster_config(config)
    assert expected in str(exc.value)


def test_slurm_without_a_cluster_file_and_a_file_without_slurm_are_refused(tmp_path):
    with pytest.raises(UsageError, match="--scheduler slurm: give the queue"):
        cluster.check_options(SimpleNamespace(jobs=None, scheduler="slurm", cluster_config=None))
    with pytest.raises(UsageError, match="only for --scheduler slurm or pbs"):
        cluster.check_options(SimpleNamespace(jobs=None, scheduler="local", cluster_config=str(tmp_path / "c.toml")))
    with pytest.raises(UsageError, match="--jobs 0"):
        cluster.check_options(SimpleNamespace(jobs=0, scheduler="local", cluster_config=None))


# --------------------------------------------------------------------------- pieces


def test_the_kernel_cache_is_where_taichi_keeps_it(monkeypatch):
    import taichi as ti

    # Taichi read $TI_OFFLINE_CACHE_FILE_PATH (set or not) when it started: the same answer
    assert cluster.kernel_cache_dir() == ti.lang.impl.default_cfg().offline_cache_file_path
    monkeypatch.delenv(cluster.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", "/scratch/xdg")
    assert cluster.kernel_cache_dir() == "/scratch/xdg/taichi/ticache"
    monkeypatch.setenv(cluster.CACHE_ENV, "/scratch/ticache")
    assert cluster.case_env(cluster.Job("x", (), "x.log"))[cluster.CACHE_ENV] == "/scratch/ticache"


@pytest.mark.quick
def test_grid_names_and_values():
    cases = sweep.grid_cases(["plate.velocity=4,5.5", "output.plate_map=[25],[5, 5]", "time.scheme=verlet"])
    assert [c.name for c in cases] == [
        "plate2d_plate.velocity=4_output.plate_map=25_time.scheme=verlet",
        "plate2d_plate.velocity=4_output.plate_map=5-5_time.scheme=verlet",
        "plate2d_plate.velocity=5.5_output.plate_map=25_time.scheme=verlet",
        "plate2d_plate.velocity=5.5_output.plate_map=5-5_time.scheme=verlet"]
    assert cases[1].overrides() == ["plate.velocity=4", "output.plate_map=[5, 5]", "time.scheme=verlet"]
    for bad, message in (("plate.velocity", "expected KEY=V1,V2"), ("plate.velocity=4,", "expected KEY=V1,V2"),
                         ("plate.velocity=4,4.0", "the value 4 is given twice")):
        with pytest.raises(UsageError, match=message):
            sweep.parse_grid([bad])
    with pytest.raises(UsageError, match="already a --grid key"):
        sweep.parse_grid(["plate.velocity=4", "plate.velocity=5"])
    from taichi_sph.config.scene import SceneError
    with pytest.raises(SceneError, match="plate.velocity"):  # --set may not set a grid key: the name would lie
        sweep.run_grid("unused", ["plate.velocity=4,5"], extra_overrides=["plate.velocity=3"])
    with pytest.raises(SceneError, match="plate.velocty"):  # a bad key refused before anything runs
        sweep.run_grid("unused", ["plate.velocty=4,5"])


def test_progress_lines_in_a_log_and_on_a_terminal():
    log = io.StringIO()
    p = cluster.Progress("sweep", 3, stream=log, out=log)
    p.started("a")
    p.on_event((0.0, {"case": "b", "state": "started"}))
    p.finished("a", ok=True)
    p.finished("b", ok=False)
    lines = log.getvalue().splitlines()
    assert lines[0].startswith("sweep: 0 of 3 done, 1 running, 0 failed, 2 waiting; elapsed 0 s, ETA ?")
    assert lines[-1].startswith("sweep: 1 of 3 done, 0 running, 1 failed, 1 waiting; elapsed 0 s, ETA ")
    assert "\r" not in log.getvalue()

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    screen = Terminal()
    p = cluster.Progress("sweep", 2, stream=screen, out=screen)
    p.started("a")
    p.say("a.h5: complete")
    # the line is redrawn in place, and cleared before a line of its own is printed above it
    assert screen.getvalue() == ("\r\033[Ksweep: 0 of 2 done, 1 running, 0 failed, 1 waiting; elapsed 0 s, ETA ?"
                                 "\r\033[Ka.h5: complete\n"
                                 "\r\033[Ksweep: 0 of 2 done, 1 running, 0 failed, 1 waiting; elapsed 0 s, ETA ?")


def test_a_called_case_is_kept_with_its_inputs(tmp_path):
    job = cluster.call_job("c", "taichi_sph.studies.study_report:spread", {"values_by_dx": {}}, tmp_path, cpu=False)
    result = cluster.run_job(job)
    assert result.ok and result.file == str(tmp_path / "c.json")
    assert cluster.stored_result(tmp_path / "c.json", {"values_by_dx": {}}) == {}
    assert cluster.stored_result(tmp_path / "c.json", {"values_by_dx": {"0.1": 1.0}}) is None  # other inputs
    assert not cluster.partial_path(tmp_path / "c.json").exists()


# --------------------------------------------------------------------------- without the cluster extra


@pytest.mark.parametrize("command", [["sweep", "{out}", "--grid", "time.end=0.001", "--scheduler", "tcp://127.0.0.1:8786"],
                                     ["study", "{out}", "--scheduler", "slurm"],
                                     ["hard-cases", "--out", "{out}", "--scheduler", "pbs"],
                                     ["sweep", "{out}", "--scheduler", "tcp://127.0.0.1:8786"]])
def test_without_dask_the_cluster_commands_exit_2_naming_the_extra(command, tmp_path, monkeypatch, capsys):
    """`pip install taichi-sph` leaves Dask out: sweep, study and hard-cases on a scheduler that
    needs it (tcp, slurm, pbs) exit 2 with one line naming the extra, before any case or file is
    made; the local scheduler runs them in a process pool (test_local_pool.py).
    (A None in sys.modules makes `import distributed` raise ImportError, as when it is absent.)"""
    from taichi_sph import cli as command_line

    monkeypatch.setitem(sys.modules, "distributed", None)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_status:
        command_line.main([a.format(out=out) for a in command])
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_status.value.code == 2 and len(err) == 1, err
    assert 'pip install "taichi-sph[cluster]"' in err[0] and "distributed is not installed" in err[0]
    assert not out.exists() or not any(out.iterdir())


def test_slurm_without_dask_jobqueue_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask_jobqueue", None)
    with pytest.raises(UsageError, match=r"dask_jobqueue is not installed; .*taichi-sph\[cluster\]"):
        cluster.check_options(SimpleNamespace(jobs=None, scheduler="slurm", cluster_config=None))
