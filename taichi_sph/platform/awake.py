"""Keep the CPUs awake between Taichi's parallel loops (on a virtual machine).

Every top-level loop of a Taichi kernel on the CPU backend is handed to a pool of worker
threads, which sleep on a condition variable between loops. The step kernel runs a couple
of dozen such loops per time step, each a fraction of a millisecond. On a virtual machine a
CPU with nothing to run halts, and the hypervisor takes it back; waking it for the next
loop then takes up to milliseconds, while the loop is over sooner. Measured on the 2-vCPU
KVM machine this project is developed on: a 60,000-iteration loop with 2.7 ms of pair
arithmetic took as long on two threads as on one, and the whole step used 1.02 CPUs.

A CPU that is never idle is never halted. `start` runs one spinning process per CPU at the
idle scheduling class (SCHED_IDLE on Linux, else the lowest nice level): it runs only when
nothing else wants that CPU, so a waking worker takes the CPU at once, and it takes
nothing the solver wants. The price is power: every CPU stays busy for the whole run, so
it is off on bare metal unless asked for. It gains most where loops are short (the seed's
60,000 particles: 1.3-1.9x on a 2-vCPU KVM guest) and nothing where they are long (240,000;
docs/performance.md).

Modes (`--keep-awake`, default $TAICHI_SPH_KEEP_AWAKE, else "auto"): "on", "off", and "auto":
for the cpu backend on a virtual machine (/proc/cpuinfo has the "hypervisor" flag) with more
than one CPU, a start-up measurement decides. Whether waking a CPU is slow is the host's
property, not the CPU model's: on a 2-vCPU Intel Xeon KVM guest the spinners made the seed's
step 1.3-1.9x faster, on a 2-vCPU AMD EPYC KVM guest they gained nothing
(docs/performance.md). So `auto` times a probe shaped like the step (many short parallel
loops, a host sync after each launch) with the spinners off and on, alternately, and keeps
them only if they shorten it by a clear margin (`SPINNER_GAIN`). The spinners end with this
process (atexit, and each also watches its parent).
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
import time

MODES = ("auto", "on", "off")
ENV = "TAICHI_SPH_KEEP_AWAKE"

# The spinner: a bare interpreter (no site packages) in the idle class that exits when its
# parent does (PR_SET_PDEATHSIG where the C library has prctl, and a parent check anyway).
_SPIN = """
import os, sys
parent = int(sys.argv[1])
try:
    os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
except (AttributeError, OSError):
    os.nice(19)
try:
    import ctypes, signal
    ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
except Exception:
    pass
while os.getppid() == parent:
    for _ in range(200000):
        pass
"""

_spinners: list[subprocess.Popen] = []

# `auto` keeps the spinners when the probe's fastest run with them is at most this fraction
# of its fastest run without: a clear gain, not the noise of a shared machine
SPINNER_GAIN = 0.85
PROBE_TRIALS = 5  # runs of the probe with and without spinners, alternated
PROBE_LAUNCHES = 5  # launches per run, each followed by a sync
PROBE_SIZE = 65536  # iterations of each of the probe kernel's parallel loops
PROBE_LOOPS = 16


def on_virtual_machine() -> bool:
    try:
        with open("/proc/cpuinfo") as info:
            return any(line.startswith("flags") and " hypervisor" in line for line in info)
    except OSError:
        return False


def cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def check_mode(mode: str) -> None:
    if mode not in MODES:
        from taichi_sph.errors import UsageError
        raise UsageError(f"--keep-awake (or ${ENV}) = {mode!r}: expected one of {', '.join(MODES)}")


def wanted(mode: str, on_cpu_backend: bool) -> bool:
    """May spinners run for `mode` on this machine and backend? (With "auto", the start-up
    measurement then decides: `start`.)"""
    check_mode(mode)
    if mode == "auto":
        return on_cpu_backend and on_virtual_machine() and cpu_count() > 1
    return mode == "on"


def start(mode: str, on_cpu_backend: bool) -> int:
    """Start one spinner per CPU if `mode` asks for it (once per process); return how many run.
    With "auto", only if the start-up measurement finds that they help (Taichi started)."""
    if not wanted(mode, on_cpu_backend):
        return len(_spinners)
    if not _spinners:
        _spawn()
        if mode == "auto" and not spinners_help(_probe_seconds):
            stop()
    return len(_spinners)


def _spawn() -> None:
    for _ in range(cpu_count()):
        _spinners.append(subprocess.Popen([sys.executable, "-S", "-c", _SPIN, str(os.getpid())],
                                          stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL, close_fds=True))
    atexit.register(stop)


def spinners_help(seconds) -> bool:
    """The start-up decision: seconds(on) times the probe with the spinners on or off (the
    spinners running when called); alternated PROBE_TRIALS times, fastest against fastest."""
    times = {True: [], False: []}
    for trial in range(PROBE_TRIALS):
        for on in ((True, False) if trial % 2 == 0 else (False, True)):
            times[on].append(seconds(on))
    return min(times[True]) <= SPINNER_GAIN * min(times[False])


def _probe_seconds(on: bool) -> float:
    """Seconds for PROBE_LAUNCHES launches of the probe kernel, each synced, with the spinners
    on or off (suspended: SIGSTOP, SIGCONT)."""
    import signal

    import taichi as ti

    kernel = _probe_kernel()
    for spinner in _spinners:
        os.kill(spinner.pid, signal.SIGCONT if on else signal.SIGSTOP)
    time.sleep(0.02)  # let a woken spinner reach its loop
    kernel()
    ti.sync()
    start = time.perf_counter()
    for _ in range(PROBE_LAUNCHES):
        kernel()
        ti.sync()
    seconds = time.perf_counter() - start
    for spinner in _spinners:
        os.kill(spinner.pid, signal.SIGCONT)
    return seconds


_probe = None


def _probe_kernel():
    """A kernel shaped like the step's: PROBE_LOOPS short parallel loops, one after the other."""
    global _probe
    if _probe is None:
        import taichi as ti

        values = ti.field(ti.f32, PROBE_SIZE)

        @ti.kernel
        def probe():
            for _ in ti.static(range(PROBE_LOOPS)):
                for i in values:
                    values[i] = 0.5 * values[i] + 1.0

        _probe = probe
    return _probe


def stop() -> None:
    while _spinners:
        spinner = _spinners.pop()
        spinner.kill()
        spinner.wait()


def running() -> int:
    return len(_spinners)


def add_option(parser) -> None:
    """The commands' --keep-awake option; its default is $TAICHI_SPH_KEEP_AWAKE, else auto
    (the variable also reaches the runs that `sweep` starts)."""
    default = os.environ.get(ENV, "auto")  # checked when used (`wanted`), with a clear error
    parser.add_argument("--keep-awake", default=default, choices=MODES,
                        help="keep idle CPUs from halting between Taichi's parallel loops: auto "
                             "= on for the cpu backend on a virtual machine if a start-up measurement "
                             "finds it faster; on; off "
                             f"(default ${ENV}, else auto)")


def start_backend(arch: str, fp: int, keep_awake: str = "off", kernel_profiler: bool = False):
    """backend.init(arch, fp), then the spinners that `keep_awake` asks for; returns the Backend."""
    from taichi_sph.platform import backend
    check_mode(keep_awake)  # before Taichi starts: the first error the user made
    started = backend.init(arch, fp, kernel_profiler=kernel_profiler)
    start(keep_awake, not started.is_gpu)
    return started
