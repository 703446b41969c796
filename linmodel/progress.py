"""Progress output for long runs: a live line on a terminal, a line every 30 s otherwise."""
from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total_theta: float, enabled: bool | None = None, stream=None, label="linmodel"):
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.enabled = True if enabled is None else enabled
        self.total = total_theta
        self.label = label
        self.t0 = time.perf_counter()
        self.last = self.t0
        self.steps = 0
        self.every = 0.2 if self.tty else 30.0

    def update(self, theta: float, steps_done: int, slipping: int, force: bool = False):
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self.last < self.every:
            return
        rate = steps_done / max(now - self.t0, 1e-9)
        msg = (f"{self.label}: theta {theta:8.4f} / {self.total:g}  {rate:9.0f} steps/s  "
               f"slipping {slipping:6d}  {now - self.t0:7.1f} s")
        if self.tty:
            self.stream.write("\r" + msg)
        else:
            self.stream.write(msg + "\n")
        self.stream.flush()
        self.last = now

    def close(self):
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()
