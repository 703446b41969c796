"""How long an engine may run and how often it checkpoints (``RunLimits``), and their flags on
every command that runs an engine. Operational settings: never part of a result's cache key."""
from __future__ import annotations

import argparse
import dataclasses
import math

from .protocol import ProtocolError


@dataclasses.dataclass(frozen=True)
class RunLimits:
    """time_limit          seconds this run may take in all (None: no limit)
    stall_minutes       minutes without a progress line from the engine before it is stopped
    checkpoint_minutes  minutes of wall time between checkpoints
    stop_seconds        how long an engine asked to checkpoint and stop may take to do so
    """

    time_limit: float | None = None
    stall_minutes: float = 20.0
    checkpoint_minutes: float = 5.0
    stop_seconds: float = 120.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None and f.name == "time_limit":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                unit = "minutes" if f.name.endswith("minutes") else "seconds"
                raise ProtocolError(f"{f.name} ({FLAGS.get(f.name, f.name)}) must be a finite number > 0 {unit}, "
                                    f"got {v!r}")


FLAGS = dict(time_limit="--time-limit", stall_minutes="--stall-minutes", checkpoint_minutes="--checkpoint-minutes")
DEFAULT = RunLimits()


def add_limit_args(p: argparse.ArgumentParser):
    g = p.add_argument_group("limits and checkpoints (never part of a result's cache key)")
    g.add_argument("--time-limit", "--wall-time-limit", dest="time_limit", type=float, default=None,
                   metavar="SECONDS", help="stop each engine after this many seconds in all, keeping its checkpoint "
                                           "(default: no limit)")
    g.add_argument("--stall-minutes", type=float, default=DEFAULT.stall_minutes,
                   help="stop an engine that prints no progress line for this long, keeping its checkpoint")
    g.add_argument("--checkpoint-minutes", type=float, default=DEFAULT.checkpoint_minutes,
                   help="minutes of wall time between an engine's checkpoints (a rerun of the same command "
                        "resumes from the last one)")


def limits_from_args(a) -> RunLimits:
    """ProtocolError (one line naming the flag) for a bad value."""
    return RunLimits(time_limit=a.time_limit, stall_minutes=a.stall_minutes, checkpoint_minutes=a.checkpoint_minutes)
