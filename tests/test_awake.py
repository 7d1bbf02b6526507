"""The CPU spinners of --keep-awake (taichi_sph/platform/awake.py): when they run, at which priority,
and that they never outlive the process that started them."""

import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import ROOT

from taichi_sph.errors import UsageError
from taichi_sph.platform import awake

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SCHED_IDLE and /proc are Linux's")


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split(")")[-1].split()[0] != "Z"  # a zombie has ended
    except FileNotFoundError:
        return False


def wait_until(condition, seconds: float = 10.0) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


@pytest.mark.quick
def test_modes(monkeypatch):
    monkeypatch.setattr(awake, "cpu_count", lambda: 2)
    monkeypatch.setattr(awake, "on_virtual_machine", lambda: True)
    assert awake.wanted("auto", on_cpu_backend=True)
    assert not awake.wanted("auto", on_cpu_backend=False)  # a GPU backend: the host only waits
    assert awake.wanted("on", on_cpu_backend=False) and not awake.wanted("off", on_cpu_backend=True)
    monkeypatch.setattr(awake, "on_virtual_machine", lambda: False)
    assert not awake.wanted("auto", on_cpu_backend=True)  # bare metal wakes its CPUs in microseconds
    monkeypatch.setattr(awake, "on_virtual_machine", lambda: True)
    monkeypatch.setattr(awake, "cpu_count", lambda: 1)
    assert not awake.wanted("auto", on_cpu_backend=True)  # nothing to wake
    with pytest.raises(UsageError, match="'sometimes'"):
        awake.wanted("sometimes", on_cpu_backend=True)


def test_auto_keeps_the_spinners_only_for_a_clear_gain_measured_alternately():
    calls = []

    def timings(on_seconds, off_seconds):
        def seconds(on):
            calls.append(on)
            return on_seconds if on else off_seconds
        return seconds

    assert awake.spinners_help(timings(0.6, 1.0))  # a woken CPU's halt avoided: 0.6 of the time
    assert not awake.spinners_help(timings(0.9, 1.0))  # within the margin: not worth the power
    assert not awake.spinners_help(timings(1.2, 1.0))
    # on and off alternate (on, off, off, on, ...), as many runs of each
    assert calls[:4] == [True, False, False, True] and calls.count(True) == calls.count(False)


def test_auto_runs_its_measurement_and_keeps_or_stops_the_spinners(monkeypatch):
    monkeypatch.setattr(awake, "wanted", lambda mode, on_cpu_backend: True)
    awake.stop()  # spinners an earlier test of this process left would answer for the measurement
    try:
        monkeypatch.setattr(awake, "spinners_help", lambda seconds: False)
        assert awake.start("auto", on_cpu_backend=True) == 0 and awake.running() == 0
        monkeypatch.setattr(awake, "spinners_help", lambda seconds: True)
        assert awake.start("auto", on_cpu_backend=True) == awake.cpu_count() == awake.running()
    finally:
        awake.stop()


@linux_only
def test_spinners_run_at_idle_priority_and_stop():
    assert awake.running() == 0
    try:
        count = awake.start("on", on_cpu_backend=True)
        assert count == awake.cpu_count() and awake.start("on", True) == count  # once per process
        pids = [s.pid for s in awake._spinners]
        assert wait_until(lambda: all(os.sched_getscheduler(pid) == os.SCHED_IDLE for pid in pids))
        assert all(alive(pid) for pid in pids)
    finally:
        awake.stop()
    assert awake.running() == 0 and not any(alive(pid) for pid in pids)
    assert awake.start("off", on_cpu_backend=True) == 0


@linux_only
def test_spinners_end_when_their_parent_is_killed():
    # a parent killed outright runs no atexit handler: the spinners must notice on their own
    parent = subprocess.Popen([sys.executable, "-c",
                               "import sys, time; from taichi_sph.platform import awake; awake.start('on', True); "
                               "print(' '.join(str(s.pid) for s in awake._spinners), flush=True); time.sleep(60)"],
                              cwd=ROOT, stdout=subprocess.PIPE, text=True)
    pids = [int(p) for p in parent.stdout.readline().split()]
    assert pids and all(alive(pid) for pid in pids)
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    assert wait_until(lambda: not any(alive(pid) for pid in pids)), "a spinner outlived its parent"


@pytest.mark.quick
def test_bad_mode_is_refused_before_anything_runs(tmp_path):
    out = tmp_path / "never.h5"
    env = dict(os.environ, TAICHI_SPH_KEEP_AWAKE="always")
    proc = subprocess.run([sys.executable, "-m", "taichi_sph", "run", "scenes/hydrostatic2d.toml", "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    assert proc.returncode == 2 and "TAICHI_SPH_KEEP_AWAKE" in proc.stderr and "'always'" in proc.stderr
    assert "Traceback" not in proc.stderr and not out.exists()
