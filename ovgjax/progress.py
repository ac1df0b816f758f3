"""A dependency-free progress bar on stderr."""

from __future__ import annotations

import sys
import time


class Progress:
    """``Progress(total, label)``; call ``update(done, message)``; ``close()``."""

    def __init__(self, total: int, label: str, width: int = 28):
        self.total, self.label, self.width = max(total, 1), label, width
        self.t0 = time.perf_counter()

    def update(self, done: int, message: str = "") -> None:
        frac = min(done / self.total, 1.0)
        bar = "#" * int(frac * self.width)
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / frac - elapsed if frac > 0 else 0.0
        sys.stderr.write(
            f"\r{self.label} [{bar:<{self.width}}] {done}/{self.total} "
            f"{elapsed:5.1f}s eta {eta:5.1f}s {message[:50]:<50}"
        )
        sys.stderr.flush()

    def close(self) -> None:
        sys.stderr.write("\n")
        sys.stderr.flush()
