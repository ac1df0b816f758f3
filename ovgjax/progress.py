"""A dependency-free progress bar on stderr.

On a terminal the bar redraws one line, and a clock ticks once a second
while nothing is reported yet, so a program that compiles for minutes shows
"compiling" with its elapsed time instead of a frozen line. When stderr is
not a terminal (a log file, CI) it writes plain lines instead: the start, at
most one line per ``every`` seconds, and the last. The ETA counts only work
done in this call (a resumed run's earlier steps are ``start``) and, once two
updates came, leaves out the time before the first, which is mostly
compilation.
"""

from __future__ import annotations

import sys
import threading
import time


class Progress:
    """``Progress(total, label, start=0)``; call ``update(done, message)``; ``close()``.

    ``start`` is how much of ``total`` was done before (a resumed run);
    ``waiting`` is what the line says until the first update.
    """

    def __init__(
        self,
        total: int,
        label: str,
        width: int = 28,
        start: int = 0,
        waiting: str = "compiling",
        every: float = 10.0,
        stream=None,
    ):
        self.total, self.label, self.width = max(total, 1), label, width
        self.stream = sys.stderr if stream is None else stream
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every, self.last_line = every, -1e9
        self.t0 = time.perf_counter()
        self.done, self.message = start, waiting
        self.first = None  # (time, done) of the first update
        self.start = start
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._ticker = None
        if self.tty:
            self._draw()
            self._ticker = threading.Thread(target=self._tick, daemon=True)
            self._ticker.start()
        else:
            self._line(f"{label}: {start}/{self.total}, {waiting}")

    def eta(self, now: float) -> float | None:
        """Seconds left at the rate of this call's updates (None before any work)."""
        if self.first is not None and self.done > self.first[1]:
            t, d = self.first
            return (now - t) / (self.done - d) * (self.total - self.done)
        if self.done > self.start:
            return (now - self.t0) / (self.done - self.start) * (self.total - self.done)
        return None

    def _text(self) -> str:
        now = time.perf_counter()
        eta = self.eta(now)
        eta_s = "eta   ?  " if eta is None else f"eta {eta:5.1f}s"
        return f"{self.done}/{self.total} {now - self.t0:6.1f}s {eta_s} {self.message[:60]}"

    def _draw(self) -> None:
        frac = min(self.done / self.total, 1.0)
        bar = "#" * int(frac * self.width)
        self.stream.write(f"\r{self.label} [{bar:<{self.width}}] {self._text():<90}")
        self.stream.flush()

    def _line(self, text: str) -> None:
        self.stream.write(text + "\n")
        self.stream.flush()
        self.last_line = time.perf_counter()

    def _tick(self) -> None:
        while not self._stop.wait(1.0):
            with self._lock:
                if self.first is None:
                    self._draw()

    def update(self, done: int, message: str = "") -> None:
        with self._lock:
            if self.first is None:
                self.first = (time.perf_counter(), done)
            self.done, self.message = done, message
            if self.tty:
                self._draw()
            elif done >= self.total or time.perf_counter() - self.last_line >= self.every:
                self._line(f"{self.label}: {self._text()}")

    def close(self) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join()
        with self._lock:
            if self.tty:
                self.stream.write("\n")
                self.stream.flush()
            elif self.done < self.total:
                self._line(f"{self.label}: {self._text()} (stopped)")
