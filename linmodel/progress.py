"""Progress of a long run in wall angle theta: a tqdm bar with an ETA on a terminal, a line every
30 s otherwise (logs of batch jobs stay short), and always the final angle at the end."""
from __future__ import annotations

import sys

from tqdm import tqdm


class Progress:
    def __init__(self, total_theta: float, enabled: bool | None = None, stream=None, label="linmodel"):
        self.enabled = True if enabled is None else bool(enabled)
        self.total = float(total_theta)
        self.theta = 0.0
        self.bar = None
        if self.enabled:
            stream = stream or sys.stderr
            tty = hasattr(stream, "isatty") and stream.isatty()
            self.bar = tqdm(total=self.total, desc=label, unit="theta", file=stream, dynamic_ncols=tty,
                            mininterval=0.2 if tty else 30.0, maxinterval=30.0 if tty else 60.0,
                            bar_format="{desc}: theta {n:.3f}/{total:g} |{bar}| {elapsed}<{remaining} {postfix}")

    def update(self, theta: float, steps_done: int, slipping: int, force: bool = False):
        if self.bar is None or theta <= self.theta and not force:
            return
        self.bar.set_postfix_str(f"steps {steps_done}, slipping {slipping}", refresh=False)
        self.bar.update(theta - self.theta)
        self.theta = theta

    def close(self):
        if self.bar is not None:
            if self.theta < self.total:
                self.bar.update(self.total - self.theta)
                self.theta = self.total
            self.bar.close()
