"""`taichi-sph run` reports progress on a terminal (one line redrawn in place) and in a log
(a plain line each 5 % of the simulated time: time, steps/s, ETA), quiet with --quiet."""

from __future__ import annotations

import io
import re
import subprocess
import sys
from pathlib import Path

import pytest

from taichi_sph.io.runner import Progress

ROOT = Path(__file__).resolve().parents[1]
HYDRO = ["scenes/hydrostatic2d.toml", "--set", "resolution.dx=0.05", "--set", "time.end=0.02"]
LINE = re.compile(r"^hydrostatic2d: +(\d+) %  t = ([\d.]+)/0.02 s  ([\d.]+|nan) steps/s  elapsed .+  ETA .+$")


class Terminal(io.StringIO):
    def isatty(self):
        return True


def run(tmp_path, *extra) -> tuple[str, str]:
    """Run the coarse still tank with stderr to a file; (stderr, stdout)."""
    err = tmp_path / "stderr.log"
    with open(err, "w") as fh:
        done = subprocess.run([sys.executable, "-m", "taichi_sph", "run", *HYDRO, "--out", str(tmp_path / "h.h5"),
                               "--force", *extra], stdout=subprocess.PIPE, stderr=fh, text=True, cwd=ROOT,
                              timeout=300)
    assert done.returncode == 0, err.read_text()
    return err.read_text(), done.stdout


def test_run_with_stderr_to_a_file_writes_progress_lines(tmp_path):
    stderr, stdout = run(tmp_path)
    assert "\r" not in stderr  # no redrawn bar in a log
    lines = [m for m in map(LINE.match, stderr.splitlines()) if m]
    percents = [int(m[1]) for m in lines]
    times = [float(m[2]) for m in lines]
    # a line at the first step past each 5 % mark (a step is 1 % of this run: none merges two marks)
    marks = [int(t / 0.02 / 0.05 + 1e-6) for t in times]
    assert marks == list(range(1, 21)), stderr
    assert all(abs(100 * t / 0.02 - p) <= 0.5 for t, p in zip(times[:-1], percents))  # the % is t's
    assert all(b > a for a, b in zip(times, times[1:])) and percents[-1] == 100
    assert "complete" in stdout  # the summary still goes to stdout


def test_quiet_run_writes_no_progress(tmp_path):
    stderr, _ = run(tmp_path, "--quiet")
    assert not [line for line in stderr.splitlines() if LINE.match(line)], stderr


@pytest.mark.quick
def test_log_lines_every_five_percent_and_one_for_a_long_jump():
    log = io.StringIO()
    bar = Progress(1.0, True, stream=log, name="case")
    for k in range(1, 1001):
        bar.update(k / 1000, k)
    bar.done()
    lines = log.getvalue().splitlines()
    assert len(lines) == 20 and lines[0].startswith("case:   5 %") and lines[-1].startswith("case: 100 %")
    assert all("steps/s" in line and "ETA" in line for line in lines)
    jumpy = io.StringIO()
    bar = Progress(1.0, True, stream=jumpy)
    bar.update(0.01, 1)
    bar.update(0.33, 2)  # past the 5 .. 30 % marks in one step: one line, at 33 %
    assert jumpy.getvalue().splitlines() == [jumpy.getvalue().splitlines()[0]]
    assert jumpy.getvalue().startswith(" 33 %")


@pytest.mark.quick
def test_terminal_bar_is_redrawn_in_place_and_ended():
    term = Terminal()
    bar = Progress(1.0, True, stream=term)
    bar.update(0.5, 10)
    bar.done()
    text = term.getvalue()
    assert text.startswith("\r[###############") and "t = 0.50000/1 s" in text and text.endswith("\n")
    assert text.count("\n") == 1


@pytest.mark.quick
@pytest.mark.parametrize("terminal", [True, False])
def test_disabled_progress_writes_nothing(terminal):
    stream = Terminal() if terminal else io.StringIO()
    bar = Progress(1.0, False, stream=stream)
    for k in range(1, 11):
        bar.update(k / 10, k)
    bar.done()
    assert stream.getvalue() == ""
