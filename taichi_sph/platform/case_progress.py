"""The progress line of a set of cases (sweep, study, hard-cases on Dask, platform/cluster.py):
cases done, running, failed and waiting, the elapsed time and the ETA, redrawn on a terminal and
a plain line in a log.
"""

from __future__ import annotations

import math
import sys
import threading
import time as clock

from taichi_sph.units import duration

__all__ = ["Progress", "TICK_S"]

TICK_S = 1.0  # how often the client wakes to redraw the progress line


class Progress:
    """The progress of a set of cases: '<label>: 3 of 12 done, 2 running, 1 failed, 6 waiting;
    elapsed 2 min 10 s, ETA 5 min 20 s'.

    On a terminal, one line on `stream` redrawn in place (at most every TICK_S), cleared while
    `say` prints a line of its own above it (a case's result, on `out`). Otherwise (a log file,
    a pipe, a batch job's output) the same line as a plain line each time a case starts or ends,
    and every LOG_EVERY_S while nothing changes, so a log shows how far a sweep got.
    The ETA is the elapsed time per case ended so far times the cases left (? until one ends).
    """

    LOG_EVERY_S = 60.0

    def __init__(self, label: str, total: int, stream=None, out=None):
        self.label, self.total = label, total
        self.stream = stream if stream is not None else sys.stderr
        self.out = out if out is not None else sys.stdout
        self.terminal = bool(getattr(self.stream, "isatty", lambda: False)())
        self.running: set[str] = set()
        self.done = self.failed = 0
        self.start = clock.perf_counter()
        self.last_shown = -math.inf
        self.drawn = False
        self.lock = threading.RLock()

    def line(self) -> str:
        ended = self.done + self.failed
        elapsed = clock.perf_counter() - self.start
        eta = elapsed * (self.total - ended) / ended if ended else math.nan
        waiting = max(self.total - ended - len(self.running), 0)
        return (f"{self.label}: {self.done} of {self.total} done, {len(self.running)} running, {self.failed} failed, "
                f"{waiting} waiting; elapsed {duration(elapsed)}, ETA {duration(eta)}")

    def say(self, text: str, progress: bool = False) -> None:
        """A line of its own above the progress line: on `out`, or with the progress lines on
        `stream` (progress True)."""
        with self.lock:
            self.clear()
            print(text, file=self.stream if progress else self.out, flush=True)
            if self.terminal:
                self.show(force=True)

    def started(self, name: str) -> None:
        with self.lock:
            self.running.add(name)
            self.show(force=True)

    def finished(self, name: str, ok: bool) -> None:
        with self.lock:
            self.running.discard(name)
            self.done += ok
            self.failed += not ok
            self.show(force=True)

    def on_event(self, event) -> None:
        """A Dask topic handler: (time, {"case": name, "state": "started" | "ended"}) from
        run_job (a worker's events arrive in order, so a worker's next case never shows before its
        last one has ended)."""
        message = event[1] if isinstance(event, tuple) else event
        if not isinstance(message, dict):
            return
        if message.get("state") == "started":
            self.started(str(message.get("case")))
        elif message.get("state") == "ended":
            with self.lock:
                self.running.discard(str(message.get("case")))

    def show(self, force: bool = False) -> None:
        with self.lock:
            now = clock.perf_counter()
            wait = TICK_S if self.terminal else self.LOG_EVERY_S
            if not force and now - self.last_shown < wait:
                return
            self.last_shown = now
            if self.terminal:
                self.stream.write("\r\033[K" + self.line())
                self.drawn = True
            else:
                self.stream.write(self.line() + "\n")
            self.stream.flush()

    def clear(self) -> None:
        """Take the progress line off the terminal (a line of its own follows)."""
        if self.terminal and self.drawn:
            self.stream.write("\r\033[K")
            self.stream.flush()
            self.drawn = False

    def close(self) -> None:
        with self.lock:
            if self.terminal and self.drawn:
                self.stream.write("\n")
                self.stream.flush()
                self.drawn = False
