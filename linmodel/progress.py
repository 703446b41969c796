"""Progress of a long run in wall angle theta: a tqdm bar with an ETA on a terminal; in a log
(not a terminal) one plain line every 30 s with the same numbers, so batch logs stay readable;
and always the final angle at the end."""
from __future__ import annotations

import sys
import time

from tqdm import tqdm


class Progress:
    def __init__(self, total_theta: float, enabled: bool | None = None, stream=None, label="linmodel",
                 every: float = 30.0):
        self.enabled = True if enabled is None else bool(enabled)
        self.total = float(total_theta)
        self.label = label
        self.theta = 0.0
        self.bar = None
        self.stream = stream or sys.stderr
        self.t0 = self.last = time.perf_counter()
        self.every = every
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        if self.enabled and self.tty:
            self.bar = tqdm(total=self.total, desc=label, unit="theta", file=self.stream, dynamic_ncols=True,
                            mininterval=0.2, bar_format="{desc}: theta {n:.3f}/{total:g} |{bar}| {elapsed}<{remaining} "
                                                        "{postfix}")

    def update(self, theta: float, steps_done: int, slipping: int, force: bool = False):
        if not self.enabled or (theta <= self.theta and not force):
            return
        if self.bar is not None:
            self.bar.set_postfix_str(f"steps {steps_done}, slipping {slipping}", refresh=False)
            self.bar.update(theta - self.theta)
        self.theta = theta
        now = time.perf_counter()
        if self.bar is None and (force or now - self.last >= self.every):
            self._line(now, steps_done, slipping)
            self.last = now

    def _line(self, now, steps_done, slipping):
        done = self.theta / self.total if self.total > 0 else 1.0
        eta = (now - self.t0) * (1 - done) / done if done > 0 else float("nan")
        self.stream.write(f"{self.label}: theta {self.theta:.3f}/{self.total:g} ({done:.0%}), {now - self.t0:.0f} s, "
                          f"about {eta:.0f} s left, steps {steps_done}, slipping {slipping}\n")
        self.stream.flush()

    def close(self):
        if not self.enabled:
            return
        if self.bar is not None:
            if self.theta < self.total:
                self.bar.update(self.total - self.theta)
            self.bar.close()
        else:
            self.theta = self.total
            self.stream.write(f"{self.label}: theta {self.total:g}/{self.total:g} done in "
                              f"{time.perf_counter() - self.t0:.1f} s\n")
            self.stream.flush()
