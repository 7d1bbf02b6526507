"""Where a set of cases runs (studies/cases.py): on Dask, here, on a running cluster, or as SLURM / PBS jobs,
or without Dask in a local pool.

A case is a `Job`: a `python -m ...` command line that writes one result file (a run's HDF5
file, or a study row as JSON). `session` makes the Dask client for a `--scheduler`:

- ``local`` (the default): a LocalCluster of `jobs` worker processes on this machine, the cores
  shared out among them (cores_per_worker). Where Dask is not installed (`pip install
  taichi-sph` without the cluster extra), a LocalPool instead: `jobs` threads of this process,
  each running one case at a time through the same run_job, so the files and tables are the same;
- ``tcp://HOST:PORT`` (any Dask address): a running scheduler and its workers;
- ``slurm`` or ``pbs``: dask-jobqueue submits worker jobs with the queue, cores, memory and
  walltime of a small TOML file (load_cluster_config; docs/cluster.md has an example).

A running scheduler's address, SLURM and PBS need the cluster extra (require_dask).

`run_jobs` submits each job as a future when a worker is free for it (so the next free worker
takes the next case, as a pool does) and collects them as they end, with `Progress` lines
(cases done, running, failed, waiting, the ETA; platform/case_progress.py). Each job runs on a worker as a subprocess
(run_job), so a case that blows up, is refused or crashes cannot take a worker, the scheduler or
the other cases down, and each case gets its own Taichi runtime.

What a fault does:

- a worker that dies mid-case (killed, out of memory, its node gone): the scheduler gives the
  case to another worker (Dask reschedules the tasks of a lost worker; after
  distributed.scheduler.allowed-failures losses, 3 by default, the case is reported failed).
  Its subprocess dies with it (PR_SET_PDEATHSIG), so two copies never write one file;
- a case whose command fails (a blow-up exits 3, a refused scene 2): its result says how, the
  other cases go on;
- the file: a case writes it in the folder partial/ beside its final place, and run_job moves
  it there only after the command exits 0, so a file under its final name is always complete.
  A failed case's file is moved to failed/ (a blown-up run holds everything up to the
  blow-up); an interrupted one (exit 130) stays in partial/, from which the next run resumes
  it. The folders keep the file's own name, so files that name it (a run's XDMF index) move
  with it and still point at it.

Each worker holds one unit of the resource ``case`` and every case asks for one, so a worker runs
one case at a time on all its threads (TI_CPU_MAX_NUM_THREADS = the worker's nthreads).

- Ctrl-C or SIGTERM at the client: the cases not started are not, the running ones get one
  SIGINT (interrupt_cases) and close their files resumable.

Kernels: every case on a machine uses Taichi's offline kernel cache at the same path
(kernel_cache_dir, passed on to each case as TI_OFFLINE_CACHE_FILE_PATH), so a kernel is
compiled once per machine: a case loads the kernels that a case with the same kernels compiled
before it. Taichi writes them to the cache when the case's process ends, so cases that run side
by side each compile their own. What that saves is measured in docs/cluster.md.

This module imports neither taichi nor dask at import time: it is imported on every worker and
by the command line.
"""

from __future__ import annotations

import importlib
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time as clock
import uuid
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor
from concurrent.futures import wait as wait_for_futures
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

from taichi_sph.errors import EXIT_INTERRUPTED, EXIT_USAGE, UsageError, UserError
from taichi_sph.platform.case_progress import TICK_S, Progress  # Progress re-exported as cluster.Progress

__all__ = [
    "SCHEDULERS",
    "Job",
    "JobResult",
    "Progress",
    "Session",
    "session",
    "run_jobs",
    "run_job",
    "kernel_cache_dir",
    "cores_per_worker",
    "load_cluster_config",
    "jobqueue_cluster",
    "call_job",
    "stored_result",
    "partial_path",
    "failed_path",
    "add_options",
    "check_options",
    "require_dask",
    "dask_installed",
    "LocalPool",
    "CLUSTER_EXTRA",
    "workers_for",
]

SCHEDULERS = ("local", "slurm", "pbs")
RESOURCE = "case"  # each worker holds one: one case at a time per worker
# Taichi reads every ti.init option from the environment as TI_<OPTION> (taichi/lang/misc.py,
# _EnvironmentConfigurator): the CPU thread pool of a case, and where its kernel cache is.
THREADS_ENV = "TI_CPU_MAX_NUM_THREADS"
CACHE_ENV = "TI_OFFLINE_CACHE_FILE_PATH"
EVENT_TOPIC = "taichi-sph-cases"
PARTIAL = "partial"  # folders beside the final files: a glob of the results (OUT/*.h5) skips them
FAILED = "failed"
STOP_WAIT_S = 60.0  # after a Ctrl-C, how long the running cases get to close their files


# --------------------------------------------------------------------------- where and how much


def partial_path(final: Path) -> Path:
    """Where a case writes the file that becomes `final`."""
    return final.parent / PARTIAL / final.name


def failed_path(final: Path) -> Path:
    """Where the file of a failed case is kept."""
    return final.parent / FAILED / final.name


def kernel_cache_dir() -> str:
    """Where Taichi keeps its offline kernel cache on this machine (Taichi 1.7's rule, checked
    against taichi's default_cfg in tests/test_cluster.py): $TI_OFFLINE_CACHE_FILE_PATH, else
    $XDG_CACHE_HOME/taichi/ticache, else ~/.cache/taichi/ticache."""
    if os.environ.get(CACHE_ENV):
        return os.environ[CACHE_ENV]
    home = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(home, "taichi", "ticache")


def cores_per_worker(workers: int) -> int:
    """This machine's cores shared among `workers` cases running side by side (at least 1)."""
    return max(1, (os.cpu_count() or 1) // max(1, int(workers)))


def workers_for(scheduler: str, jobs: int | None, cases: int, default: int) -> int:
    """The workers to start for `cases` cases: --jobs (else `default`) but no more than there
    are cases, so the cores go to the cases there are; on SLURM / PBS --jobs, else one per case."""
    if scheduler_kind(scheduler) in ("slurm", "pbs"):
        return cases if jobs is None else jobs
    return max(1, min(default if jobs is None else jobs, cases))


def scheduler_kind(scheduler: str) -> str:
    """'local', 'slurm', 'pbs' or 'address' (a Dask address such as tcp://HOST:8786)."""
    if scheduler in SCHEDULERS:
        return scheduler
    if "://" in scheduler:
        return "address"
    raise UsageError(f"--scheduler {scheduler}: expected local, slurm, pbs or a Dask scheduler address "
                     "such as tcp://HOST:8786")


def add_options(q, jobs_default: str) -> None:
    """--jobs, --scheduler and --cluster-config, as sweep, study and hard-cases take them."""
    q.add_argument("--jobs", type=int, default=None, help=f"cases run at once (default: {jobs_default}; "
                   "on slurm / pbs the workers asked for, default a worker per case)")
    q.add_argument("--scheduler", default="local",
                   help="local (a Dask cluster on this machine, the default; without Dask, a pool of local "
                        "processes), tcp://HOST:PORT (a running Dask scheduler), slurm or pbs (worker jobs "
                        "from --cluster-config)")
    q.add_argument("--cluster-config", dest="cluster_config", metavar="FILE.toml", default=None,
                   help="queue, cores, memory and walltime of the slurm / pbs jobs (docs/cluster.md)")


CLUSTER_EXTRA = 'pip install "taichi-sph[cluster]"'


def dask_installed() -> bool:
    """Whether Dask's distributed imports (`pip install taichi-sph` leaves it out)."""
    try:
        importlib.import_module("distributed")
    except ImportError:
        return False
    return True


def require_dask(scheduler: str, kind: str) -> None:
    """UsageError naming the `cluster` extra when a scheduler that is Dask's lacks it: a running
    scheduler's address needs distributed, SLURM / PBS dask-jobqueue too. --scheduler local
    needs none: without Dask its cases run in a LocalPool."""
    if kind == "local":
        return
    needed = ("distributed", "dask_jobqueue") if kind in ("slurm", "pbs") else ("distributed",)
    for name in needed:
        try:
            importlib.import_module(name)
        except ImportError:
            raise UsageError(f"--scheduler {scheduler}: sweep, study and hard-cases run their cases there on "
                             f"Dask, and {name} is not installed; install the cluster extra: {CLUSTER_EXTRA} "
                             "(--scheduler local needs none)") from None


def check_options(args) -> None:
    """UsageError for a bad --jobs, --scheduler or --cluster-config pairing, or Dask missing
    where the scheduler needs it, before anything starts (args without these options pass: the
    defaults)."""
    jobs = getattr(args, "jobs", None)
    if jobs is not None and jobs < 1:
        raise UsageError(f"--jobs {jobs}: expected at least 1")
    scheduler = getattr(args, "scheduler", "local")
    config = getattr(args, "cluster_config", None)
    kind = scheduler_kind(scheduler)
    require_dask(scheduler, kind)
    if config is not None and kind not in ("slurm", "pbs"):
        raise UsageError(f"--cluster-config {config}: only for --scheduler slurm or pbs (not {scheduler})")
    if kind in ("slurm", "pbs"):
        if config is None:
            raise UsageError(f"--scheduler {scheduler}: give the queue, cores, memory and walltime with "
                             "--cluster-config FILE.toml (docs/cluster.md)")
        load_cluster_config(config)


# --------------------------------------------------------------------------- the cluster file


# key -> (type, what it sets); the types are checked before anything is submitted
CONFIG_KEYS = {
    "queue": (str, "the partition (SLURM -p) or queue (PBS -q)"),
    "account": (str, "the account charged (SLURM -A, PBS -A)"),
    "cores": (int, "cores per job; the job's worker runs one case at a time on all of them"),
    "memory": (str, "memory per job, e.g. \"8GB\""),
    "walltime": (str, "the job's time limit, HH:MM:SS"),
    "processes": (int, "workers per job (default 1), the cores shared among them"),
    "job_script_prologue": (list, "shell lines run before the worker starts (module load, a venv)"),
    "job_extra_directives": (list, "further #SBATCH / #PBS directives"),
    "local_directory": (str, "the workers' scratch directory"),
    "python": (str, "the Python of the workers (default: this one)"),
    "interface": (str, "the network interface the workers listen on, e.g. \"ib0\""),
}
REQUIRED_KEYS = ("cores", "memory")


def load_cluster_config(path: str | Path) -> dict:
    """The options of a --cluster-config TOML file (keys of CONFIG_KEYS at its top level);
    raises UsageError naming the file, the key and what was expected."""
    from taichi_sph.platform.tomlcompat import tomllib

    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise UsageError(f"--cluster-config {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"--cluster-config {path}: cannot be read ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"--cluster-config {path}: not valid TOML ({exc})") from None
    for key, value in raw.items():
        if key not in CONFIG_KEYS:
            raise UsageError(f"--cluster-config {path}: unknown key {key!r}; expected some of "
                             f"{', '.join(CONFIG_KEYS)}")
        kind, what = CONFIG_KEYS[key]
        ok = isinstance(value, kind) and not isinstance(value, bool)
        if kind is list:
            ok = ok and all(isinstance(item, str) for item in value)
        if kind is int:
            ok = ok and value >= 1
        if not ok:
            expected = {int: "a whole number of at least 1", str: "a string", list: "a list of strings"}[kind]
            raise UsageError(f"--cluster-config {path}: {key} = {value!r}: expected {expected} ({what})")
    missing = [key for key in REQUIRED_KEYS if key not in raw]
    if missing:
        raise UsageError(f"--cluster-config {path}: {', '.join(missing)} missing ({CONFIG_KEYS[missing[0]][1]})")
    if raw["cores"] % raw.get("processes", 1):
        raise UsageError(f"--cluster-config {path}: cores = {raw['cores']} is not a multiple of "
                         f"processes = {raw['processes']}")
    return raw


def jobqueue_cluster(kind: str, config: str | Path | dict):
    """A dask-jobqueue SLURMCluster or PBSCluster from a cluster file (or its loaded options),
    its workers each holding one `case`; nothing is submitted until it is scaled. Its
    job_script() is the script each job runs."""
    from dask_jobqueue import PBSCluster, SLURMCluster

    options = dict(config) if isinstance(config, dict) else load_cluster_config(config)
    options.setdefault("processes", 1)  # dask-jobqueue's own default splits the cores into ~sqrt(cores) workers
    cls = {"slurm": SLURMCluster, "pbs": PBSCluster}[kind]
    return cls(**options, worker_extra_args=["--resources", f"{RESOURCE}=1"], silence_logs="error")


# --------------------------------------------------------------------------- one case


@dataclass(frozen=True)
class Job:
    """One case as a worker runs it.

    argv: the interpreter's arguments, e.g. ("-m", "taichi_sph", "run", ...): the worker runs
    them with its own Python (its machine's path to it). log: the command line, stdout and
    stderr go there. final: the case's file once the command has exited 0; the command writes
    it as partial_path(final) (None: it writes no file). companions: suffixes of files the
    command writes beside it (".xdmf": x.h5 -> x.xdmf), moved with it. cpu: the case runs on the
    CPU backend, so it gets the worker's threads (THREADS_ENV).
    """

    name: str
    argv: tuple[str, ...]
    log: str
    final: str | None = None
    companions: tuple[str, ...] = ()
    cpu: bool = True

    def command(self) -> list[str]:
        return [sys.executable, *self.argv]


@dataclass(frozen=True)
class JobResult:
    """How a job ended. status: 'complete' (exit 0, the file under its final name), 'failed' or
    'interrupted' (exit 130, the file left .partial for a resume). file: where its file is now
    (None when it wrote none). message: for a failure, how it ended and its last line of error
    output. worker / host / kernel_cache / threads: where and how it ran."""

    name: str
    status: str
    returncode: int | None
    elapsed: float = 0.0
    message: str = ""
    file: str | None = None
    worker: str = ""
    host: str = ""
    kernel_cache: str = ""
    threads: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "complete"


def exit_description(returncode: int) -> str:
    if returncode < 0:
        try:
            return f"killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"killed by signal {-returncode}"
    return f"exit {returncode}"


def last_line(*texts: str) -> str:
    """The last non-empty line of the first text that has one."""
    for text in texts:
        lines = [line.strip() for line in text.splitlines() if line.strip()]
        if lines:
            return lines[-1]
    return ""


def _current_worker():
    """The Dask worker running this task, or None when run_job is called outside one."""
    try:
        from distributed import get_worker
        return get_worker()
    except (ImportError, ValueError):
        return None


def _worker_threads(worker) -> int:
    """The threads a case gets: all the worker's where it runs one case at a time (it holds the
    `case` resource), one where it may run as many cases as it has threads, all of this
    machine's when run outside a worker."""
    if worker is None:
        return os.cpu_count() or 1
    if worker.state.total_resources.get(RESOURCE):
        return int(worker.state.nthreads)
    return 1


def case_env(job: Job, worker=None, threads: int | None = None) -> dict[str, str]:
    """The environment of a case: this machine's kernel cache and, on the CPU, `threads` (None:
    the worker's, _worker_threads), each unless the environment already sets it."""
    env = dict(os.environ)
    env.setdefault(CACHE_ENV, kernel_cache_dir())
    if job.cpu and THREADS_ENV not in env:
        env[THREADS_ENV] = str(threads if threads is not None else _worker_threads(worker))
    return env


_libc = None
_running: dict[str, subprocess.Popen] = {}  # the cases this process runs now, by name (interrupt_cases)
_running_lock = threading.Lock()


def interrupt_cases() -> list[str]:
    """Send SIGINT to the cases this worker runs (they stop between steps and close their files
    as resumable, exit 130); their names. Called on every worker by run_jobs on a Ctrl-C."""
    with _running_lock:
        for proc in _running.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        return list(_running)


def _ignore_interrupts_plugin():
    """A worker plugin that makes a local cluster's workers ignore SIGINT: they share the
    terminal with the client, and a worker that died of a Ctrl-C would take its case with it
    (PR_SET_PDEATHSIG) before the case closed its file. The client stops the cases instead."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreInterrupts(WorkerPlugin):
        name = "taichi-sph-ignore-interrupts"

        def setup(self, worker):
            try:
                signal.signal(signal.SIGINT, signal.SIG_IGN)
            except ValueError:  # not the main thread of the worker's process: nothing to guard
                pass

    return IgnoreInterrupts()


def _die_with_parent() -> None:
    """In the case's process, before it starts: be killed when the worker thread that started
    it dies (Linux PR_SET_PDEATHSIG), so a killed worker leaves no case writing its file."""
    if _libc is not None:
        _libc.prctl(1, int(signal.SIGKILL))


def _event(worker, name: str, state: str) -> None:
    if worker is not None:
        try:
            worker.log_event(EVENT_TOPIC, {"case": name, "state": state})
        except Exception:  # progress is a nicety: never fail a case over it
            pass


def run_job(job: Job, threads: int | None = None) -> JobResult:
    """Run one job here (on a Dask worker, or in this process): its command as a subprocess,
    then its file renamed as the module says. threads: the case's CPU threads (None: the Dask
    worker's, case_env). Never raises for a failed command."""
    global _libc
    if _libc is None and sys.platform.startswith("linux"):
        import ctypes
        _libc = ctypes.CDLL(None)  # opened here: the child only calls it (nothing to load after fork)
    worker = _current_worker()
    _event(worker, job.name, "started")
    env = case_env(job, worker, threads)
    where = dict(worker=getattr(worker, "address", ""), host=socket.gethostname(), kernel_cache=env[CACHE_ENV],
                 threads=env.get(THREADS_ENV, "") if job.cpu else "")
    command = job.command()
    Path(job.log).parent.mkdir(parents=True, exist_ok=True)
    start = clock.perf_counter()
    # A session of its own: a Ctrl-C at the terminal reaches the case only through
    # interrupt_cases (one SIGINT, after which it closes its file resumable), never twice.
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True, preexec_fn=_die_with_parent if _libc is not None else None)
    with _running_lock:
        _running[job.name] = proc
    try:
        stdout, stderr = proc.communicate()
    finally:
        with _running_lock:
            _running.pop(job.name, None)
        _event(worker, job.name, "ended")
    elapsed = clock.perf_counter() - start
    Path(job.log).write_text(" ".join(command) + "\n\n" + stdout + "\n" + stderr)
    if job.final is None:
        ok = proc.returncode == 0
        return JobResult(job.name, "complete" if ok else "failed", proc.returncode, elapsed,
                         "" if ok else f"{exit_description(proc.returncode)}: {last_line(stderr, stdout)}",
                         **where)
    final = Path(job.final)
    partial, failed = partial_path(final), failed_path(final)
    if proc.returncode == 0:
        if not partial.exists():
            return JobResult(job.name, "failed", 0, elapsed, f"exit 0 but {partial} was not written", **where)
        move(partial, final, job.companions)  # the final name appears complete or not at all
        _remove(failed, job.companions)  # an earlier attempt's failure is no longer the case's result
        return JobResult(job.name, "complete", 0, elapsed, "", str(final), **where)
    message = f"{exit_description(proc.returncode)}: {last_line(stderr, stdout)}"
    if proc.returncode == EXIT_INTERRUPTED:
        return JobResult(job.name, "interrupted", proc.returncode, elapsed, message,
                         str(partial) if partial.exists() else None, **where)
    kept = None
    if partial.exists():
        move(partial, failed, job.companions)
        kept = str(failed)
    return JobResult(job.name, "failed", proc.returncode, elapsed, message, kept, **where)


def move(source: Path, target: Path, companions: Sequence[str] = ()) -> None:
    """Move a case's file (os.replace: atomic within a file system), then the files beside it."""
    target.parent.mkdir(parents=True, exist_ok=True)
    os.replace(source, target)
    for suffix in companions:
        if source.with_suffix(suffix).exists():
            os.replace(source.with_suffix(suffix), target.with_suffix(suffix))


def _remove(path: Path, companions: Sequence[str] = ()) -> None:
    for each in (path, *(path.with_suffix(s) for s in companions)):
        if each.exists():
            each.unlink()


# --------------------------------------------------------------------------- cases that return a row


def call_job(name: str, target: str, kwargs: dict, folder: Path, cpu: bool = True) -> Job:
    """A job that calls `target` ("module:function") with `kwargs` in its own process (main,
    below) and keeps what it returns in folder/<name>.json, with the kwargs, for stored_result."""
    final = folder / f"{name}.json"
    partial = partial_path(final)
    argv = ("-m", "taichi_sph.platform.cluster", "call", target, json.dumps(kwargs), str(partial))
    return Job(name, argv, str(folder / f"{name}.log"), str(final), cpu=cpu)


def stored_result(path: Path, kwargs: dict) -> dict | None:
    """What a call_job left in `path`, if it was called with these kwargs (as JSON compares
    them); None when there is no such file or it was made with other inputs."""
    try:
        stored = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(stored, dict) or stored.get("inputs") != json.loads(json.dumps(kwargs)):
        return None
    return stored.get("result")


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m taichi_sph.platform.cluster call MODULE:FUNCTION KWARGS_JSON OUT.json`: the
    process of one call_job. A UserError is one line and exit 2, as in the command line."""
    import argparse
    import importlib

    p = argparse.ArgumentParser(prog="python -m taichi_sph.platform.cluster")
    sub = p.add_subparsers(dest="command", required=True)
    call = sub.add_parser("call", help="call a function of the package and write its result as JSON")
    call.add_argument("target", metavar="MODULE:FUNCTION")
    call.add_argument("kwargs", metavar="KWARGS_JSON")
    call.add_argument("out", metavar="OUT.json")
    args = p.parse_args(argv)
    module, _, function = args.target.partition(":")
    if not module.startswith("taichi_sph.") or not function:
        print(f"taichi-sph: error: {args.target}: expected taichi_sph.MODULE:FUNCTION", file=sys.stderr)
        return EXIT_USAGE
    kwargs = json.loads(args.kwargs)
    try:
        result = getattr(importlib.import_module(module), function)(**kwargs)
    except UserError as exc:
        print(f"taichi-sph: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(dict(inputs=kwargs, result=result), indent=1, default=float))
    return 0


# --------------------------------------------------------------------------- the client


@dataclass
class Session:
    """A Dask client (or, for --scheduler local without Dask, a LocalPool) and what it runs on.
    description: e.g. 'a local cluster of 2 workers, 1 core each'; dashboard: the dashboard's
    address ('' when the scheduler serves none); one_case_per_worker: every worker holds the
    `case` resource (else the cases are not restricted, see _worker_threads)."""

    client: object
    description: str
    dashboard: str
    one_case_per_worker: bool


def _connect(address: str):
    from distributed import Client

    try:
        # waits distributed.comm.timeouts.connect (30 s; DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT)
        return Client(address)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        detail = last_line(str(exc)) or type(exc).__name__
        raise UsageError(f"--scheduler {address}: no Dask scheduler answered there ({detail})") from None


def _dashboard(client, local: bool) -> str:
    try:
        link = client.dashboard_link
    except Exception:
        return ""
    if not link:
        return ""
    import importlib.util
    if local and importlib.util.find_spec("bokeh") is None:
        # Dask serves the address but its pages say bokeh is missing
        link += " (its pages need the bokeh package: pip install 'bokeh>=3.1')"
    return link


@contextmanager
def session(scheduler: str = "local", jobs: int = 1, cluster_config: str | Path | None = None) -> Iterator[Session]:
    """The Dask client for `scheduler` (see the module), closed (with the cluster it started)
    on leaving; for local without Dask, a LocalPool of `jobs` cases at a time. jobs: the workers
    of a local cluster, or the workers a jobqueue cluster asks for; a running cluster keeps its
    own. Raises UsageError for a bad scheduler or cluster file."""
    check_options(SimpleNamespace(jobs=jobs, scheduler=scheduler, cluster_config=cluster_config))
    kind = scheduler_kind(scheduler)
    if kind == "local" and not dask_installed():
        pool = LocalPool(jobs)
        try:
            yield Session(pool, pool.description, "", one_case_per_worker=True)
        finally:
            pool.close()
        return
    options = load_cluster_config(cluster_config) if cluster_config is not None else None
    from distributed import Client, LocalCluster

    cluster = None
    try:
        if kind == "local":
            cores = cores_per_worker(jobs)
            cluster = LocalCluster(n_workers=jobs, threads_per_worker=cores, processes=True,
                                   resources={RESOURCE: 1}, memory_limit=0, dashboard_address=":0",
                                   silence_logs=logging.ERROR)
            client = Client(cluster)
            client.register_plugin(_ignore_interrupts_plugin())
            description = f"a local cluster of {jobs} worker{'s' * (jobs > 1)}, {cores} core{'s' * (cores > 1)} each"
        elif kind == "address":
            client = _connect(scheduler)
            description = f"the scheduler at {scheduler}"
        else:
            cluster = jobqueue_cluster(kind, options)
            cluster.scale(n=jobs)
            client = Client(cluster)
            description = (f"{kind.upper()} jobs ({jobs} worker{'s' * (jobs > 1)}, "
                           f"{options['cores'] // options.get('processes', 1)} cores each, queue "
                           f"{options.get('queue', 'default')})")
        workers = client.scheduler_info().get("workers", {}).values()
        one_each = kind != "address" or (bool(workers) and all(w.get("resources", {}).get(RESOURCE)
                                                               for w in workers))
        try:
            yield Session(client, description, _dashboard(client, kind == "local"), one_each)
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


def run_jobs(client, jobs: Sequence[Job], progress: Progress, *, one_case_per_worker: bool = True,
             on_result: Callable[[int, JobResult], None] | None = None) -> list[JobResult]:
    """Run every job on the client's workers (or in a LocalPool's threads: LocalPool.run_jobs);
    return their results in the order of `jobs`. on_result(index, result) is called in this
    thread as each ends, above the progress line.

    A job is submitted when a worker is free for it (submit_to_free_workers). On
    KeyboardInterrupt (or SIGTERM, e.g. a batch job's time limit, in the main thread): the
    jobs not started are cancelled or never submitted, the running ones are sent SIGINT (interrupt_cases) and
    awaited up to STOP_WAIT_S so that their files are closed resumable, and it is raised again."""
    if isinstance(client, LocalPool):
        return client.run_jobs(jobs, progress, on_result=on_result)
    from distributed import wait

    restrictions = {RESOURCE: 1} if one_case_per_worker else None
    client.subscribe_topic(EVENT_TOPIC, progress.on_event)
    results: list[JobResult | None] = [None] * len(jobs)
    waiting = deque(range(len(jobs)))  # not submitted yet, in order
    futures: dict = {}  # submitted future -> index in jobs
    pending: set = set()  # submitted, not ended

    def submit_to_free_workers() -> None:
        # Dask gives a task that asks for a resource to a worker at once, busy or not, and work
        # stealing never moves it (measured: a worker idled 8 s of an 84 s matrix with cases
        # waiting on the other). So a case is submitted only when a worker is free for it, and
        # the next free worker takes the next case, as a pool does.
        workers = client.nthreads()  # address -> threads, of the workers there now
        slots = len(workers) if one_case_per_worker else sum(workers.values())
        free = max(slots - len(pending), 0 if pending else 1)  # none there yet (batch jobs queued): one waits
        while free > 0 and waiting:
            k = waiting.popleft()
            future = client.submit(run_job, jobs[k], key=f"{jobs[k].name}-{uuid.uuid4().hex[:8]}", pure=False,
                                   resources=restrictions)
            futures[future] = k
            pending.add(future)
            free -= 1

    def collect(done) -> None:
        for future in done:
            k = futures[future]
            _ended(progress, results, k, _result_of(future, jobs[k]), on_result)

    previous = _raise_on_sigterm()
    progress.show(force=True)
    try:
        while pending or waiting:
            submit_to_free_workers()
            try:
                done, _ = wait(pending, timeout=TICK_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                progress.show()
                continue
            pending.difference_update(done)
            collect(done)
    except KeyboardInterrupt:
        queued = [f for f in pending if jobs[futures[f]].name not in progress.running]
        client.cancel(queued)
        running = [f for f in pending if f not in queued]
        if running:
            _say_stopping(progress, len(running))
            client.run(interrupt_cases)
            try:
                wait(running, timeout=STOP_WAIT_S)
            except TimeoutError:
                pass
            collect([f for f in running if f.done()])
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        try:
            client.unsubscribe_topic(EVENT_TOPIC)
        except Exception:
            pass
        progress.close()
    return results


def _ended(progress: Progress, results: list, k: int, result: JobResult,
           on_result: Callable[[int, JobResult], None] | None) -> None:
    """A job has ended: its result kept, on_result called and the progress told, above the progress line."""
    results[k] = result
    with progress.lock:
        progress.clear()
        if on_result is not None:
            on_result(k, result)
        progress.finished(result.name, result.ok)


def _say_stopping(progress: Progress, running: int) -> None:
    """The line of an interrupt that stops the `running` cases."""
    progress.say(f"{progress.label}: interrupted; stopping {running} running case{'s' * (running > 1)} "
                 "(their files are kept to resume)", progress=True)


def _result_of(future, job: Job) -> JobResult:
    from distributed.scheduler import KilledWorker

    try:
        return future.result()
    except KilledWorker as exc:
        return JobResult(job.name, "failed", None,
                         message=f"its worker died each time it ran it ({last_line(str(exc))})")
    except Exception as exc:  # the task itself raised (a bug, a file it could not write) or was cancelled
        return JobResult(job.name, "failed", None, message=f"{type(exc).__name__}: {exc}")


# --------------------------------------------------------------------------- without Dask


class LocalPool:
    """--scheduler local where Dask is not installed: `workers` threads of this process, each
    running one case at a time through run_job (the case's command a subprocess of its own, as
    on a Dask worker) on cores_per_worker(workers) threads, the next free one taking the next
    case. run_jobs hands it the jobs; Ctrl-C and SIGTERM stop the cases as on Dask."""

    def __init__(self, workers: int):
        self.workers = workers
        self.threads = cores_per_worker(workers)
        self.executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="taichi-sph-case")

    @property
    def description(self) -> str:
        return (f"a pool of {self.workers} local process{'es' * (self.workers > 1)} at a time, {self.threads} "
                f"core{'s' * (self.threads > 1)} each (Dask is not installed)")

    def run_jobs(self, jobs: Sequence[Job], progress: Progress,
                 on_result: Callable[[int, JobResult], None] | None = None) -> list[JobResult]:
        """Every job, `workers` at a time; their results in the order of `jobs` (run_jobs)."""
        def run(job: Job) -> JobResult:
            progress.started(job.name)
            try:
                return run_job(job, self.threads)
            except Exception as exc:  # run_job itself raised (a bug, a file it could not write)
                return JobResult(job.name, "failed", None, message=f"{type(exc).__name__}: {exc}")

        results: list[JobResult | None] = [None] * len(jobs)
        futures = {self.executor.submit(run, job): k for k, job in enumerate(jobs)}
        pending = set(futures)
        previous = _raise_on_sigterm()
        progress.show(force=True)
        try:
            while pending:
                done, pending = wait_for_futures(pending, timeout=TICK_S, return_when=FIRST_COMPLETED)
                for future in done:
                    _ended(progress, results, futures[future], future.result(), on_result)
                progress.show()
        except KeyboardInterrupt:
            running = [f for f in pending if not f.cancel()]  # cancel() keeps those not started from starting
            if running:
                _say_stopping(progress, len(running))
                interrupt_cases()
                done, _ = wait_for_futures(running, timeout=STOP_WAIT_S)
                for future in done:
                    _ended(progress, results, futures[future], future.result(), on_result)
            raise
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
            progress.close()
        return results

    def close(self) -> None:
        """Cancel what has not started, kill the cases still running (those that outlived
        STOP_WAIT_S after an interrupt, as closing a local cluster kills its workers' cases) and
        wait for the threads."""
        self.executor.shutdown(wait=False, cancel_futures=True)
        with _running_lock:
            for proc in _running.values():
                if proc.poll() is None:
                    proc.kill()
        self.executor.shutdown(wait=True)


def _interrupt(signum, frame):
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _raise_on_sigterm():
    """SIGTERM stops the cases as Ctrl-C does; the handler it replaces (None off the main thread)."""
    try:
        return signal.signal(signal.SIGTERM, _interrupt)
    except ValueError:
        return None


if __name__ == "__main__":  # pragma: no cover - the process of a call_job
    sys.exit(main())
