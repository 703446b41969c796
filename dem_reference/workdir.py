"""A run's work folder: ``<result>.running-<pid>`` beside the result it becomes. A folder whose
owner is gone and which holds a checkpoint is taken over by the next request for the same
result (the same cache key), so a killed, stopped or crashed run goes on from its checkpoint;
one without a checkpoint is deleted. ``owner.json`` (pid and start time) tells a dead owner from
a live one even when its pid has been reused; ``segments.json`` lists the run's segments (the
first start and each resume) with the wall seconds each took, so that a resumed run's time is its
whole time, not its last segment's."""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import threading
from pathlib import Path

from linmodel import infra

OWNER = "owner.json"
SEGMENTS = "segments.json"
_ACTIVE: set = set()  # work folders this process is running now (threads)
_ACTIVE_LOCK = threading.Lock()


def _start_time(pid: int) -> str | None:
    """The kernel's start time of process ``pid`` (clock ticks since boot), None if it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return fields[19]
    except (OSError, IndexError):
        return None


def owner_pid(work: Path) -> int | None:
    tail = work.name.rsplit(".running-", 1)[-1].split(".", 1)[0]
    return int(tail) if tail.isdigit() else None


def _engine_inside(work: Path) -> bool:
    """Whether a process works in ``work`` (an engine whose runner died may outlive it a while)."""
    target = str(work.resolve())
    for cwd in Path("/proc").glob("[0-9]*/cwd"):
        try:
            if os.readlink(cwd) == target:
                return True
        except OSError:
            continue
    return False


def owner_alive(work: Path) -> bool:
    """Whether the process that made ``work``, or an engine it started, may still be running it."""
    with _ACTIVE_LOCK:
        if work in _ACTIVE:
            return True
    if _engine_inside(work):
        return True
    pid = owner_pid(work)
    if pid is None or pid == os.getpid():
        return False
    start = _start_time(pid)
    if start is None:
        return False
    try:
        return json.loads((work / OWNER).read_text()).get("start") == start
    except (OSError, ValueError, AttributeError):
        return True  # no record (an older run): trust the pid


def _remove(path: Path):
    shutil.rmtree(path, ignore_errors=True)


@contextlib.contextmanager
def claim(engine, final: Path, fresh: bool = False):
    """``(work, checkpoint)``: this process's work folder for the result ``final``, taken over from
    the dead run with the latest checkpoint (``checkpoint`` its description, else a new folder and
    None). ``fresh``: delete every dead run's folder instead. The folder stays after the block:
    published by the caller, or kept for a resume."""
    final.parent.mkdir(parents=True, exist_ok=True)
    best, others = None, []
    for stale in sorted(final.parent.glob(final.name + ".running-*")):
        if owner_alive(stale):
            continue
        ck = None if fresh else engine.checkpoint(stale)
        if ck is None:
            others.append(stale)
        elif best is None or ck["theta"] > best[1]["theta"]:
            if best is not None:
                others.append(best[0])
            best = (stale, ck)
        else:
            others.append(stale)
    mine = final.with_name(f"{final.name}.running-{os.getpid()}")
    with _ACTIVE_LOCK:
        n = 0
        while mine in _ACTIVE:
            n += 1
            mine = final.with_name(f"{final.name}.running-{os.getpid()}.{n}")
        _ACTIVE.add(mine)
    try:
        for p in others:
            _remove(p)
        checkpoint = None
        if best is not None:
            if best[0] != mine:
                _remove(mine)
                try:
                    os.rename(best[0], mine)  # atomic: of two requests taking it over, one wins
                    checkpoint = best[1]
                except OSError:
                    checkpoint = None
            else:
                checkpoint = best[1]
        if checkpoint is None:
            _remove(mine)
            mine.mkdir()
        infra.write_json(mine / OWNER, {"pid": os.getpid(), "start": _start_time(os.getpid())})
        yield mine, checkpoint
    finally:
        with _ACTIVE_LOCK:
            _ACTIVE.discard(mine)


def add_segment(work: Path, checkpoint: dict | None):
    """Note that a run (a resume, if ``checkpoint``) starts in ``work``."""
    segs = segments(work)
    segs.append({"resumed_from_theta": None if checkpoint is None else checkpoint["theta"]})
    infra.write_json(work / SEGMENTS, segs)


def end_segment(work: Path, seconds: float):
    """The wall seconds the latest segment took, however it ended (finished, stopped, crashed). A
    segment killed outright (SIGKILL, a lost machine) cannot say, and stays without them."""
    segs = segments(work)
    if segs:
        segs[-1]["seconds"] = float(seconds)
        infra.write_json(work / SEGMENTS, segs)


def timed_seconds(work: Path) -> tuple[float | None, int]:
    """The run's wall seconds summed over its segments, and how many segments have none (killed
    outright, or run before segments were timed): the sum is then a lower bound. (None, 0)
    without segments (a run not started by ``dem_reference.run``)."""
    segs = segments(work)
    if not segs:
        return None, 0
    timed = [s["seconds"] for s in segs if isinstance(s.get("seconds"), (int, float))]
    return float(sum(timed)), len(segs) - len(timed)


def segments(work: Path) -> list:
    try:
        segs = json.loads((Path(work) / SEGMENTS).read_text())
        return segs if isinstance(segs, list) else []
    except (OSError, ValueError):
        return []


def resumed_from(work: Path) -> list:
    """The thetas this run was resumed from, in order."""
    return [s["resumed_from_theta"] for s in segments(work) if s.get("resumed_from_theta") is not None]
