"""Run an engine as a child process: one thread, no display, a wall-time limit, the last lines
of its output kept for the error message, its marker lines shown as progress."""
from __future__ import annotations

import collections
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from linmodel import infra

TAIL_LINES = 40
# Engines started by ``execute`` and still running (several at once when runs go side by side
# in threads): ``kill_running`` ends exactly these, e.g. when the caller is interrupted.
_RUNNING: dict = {}
_RUNNING_LOCK = threading.Lock()


def kill_running() -> int:
    """Kill every engine ``execute`` started that is still running (their own process groups,
    by id); how many."""
    with _RUNNING_LOCK:
        procs = list(_RUNNING.values())
    for proc in procs:
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    return len(procs)


class DEMError(RuntimeError):
    """A DEM run that failed: the message says why and ends with the engine's last output."""


def execute(cmd, cwd: Path, *, label: str, wall_time_limit: float, env: dict | None = None,
            progress: bool = True, progress_prefixes=(), error_prefixes=(), markers=None) -> dict:
    """Run ``cmd`` in ``cwd``; DEMError on a non-zero exit, an error line (one starting with any
    of ``error_prefixes``) or a timeout, with the last output lines. Returns ``seconds``,
    ``errors`` and, per ``markers`` (name -> prefix), the time the line was first seen
    (``{name}_seconds``) and its ``key=value`` fields (``{name}_fields``)."""
    full_env = infra.thread_env(1)
    full_env["PYTHONUNBUFFERED"] = "1"
    full_env.update(env or {})
    full_env.pop("DISPLAY", None)
    tail = collections.deque(maxlen=TAIL_LINES)
    info = {"errors": []}
    markers = markers or {}
    t0 = time.time()
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=full_env,
                                cwd=str(cwd), start_new_session=True)
    except OSError as e:
        raise DEMError(f"could not start {label} ({' '.join(map(str, cmd))}): {e}") from None

    def stream():
        for raw in proc.stdout:
            line = raw.decode(errors="replace").rstrip("\n").replace("\0", "")
            tail.append(line)
            for name, prefix in markers.items():
                if line.startswith(prefix) and f"{name}_seconds" not in info:
                    info[f"{name}_seconds"] = time.time() - t0
                    info[f"{name}_fields"] = dict(re.findall(r"(\w+)=(\S+)", line))
            if error_prefixes and line.startswith(tuple(error_prefixes)):
                info["errors"].append(line)
            if progress and progress_prefixes and line.startswith(tuple(progress_prefixes)):
                print(f"[{label} {time.time() - t0:7.1f}s] {line}", file=sys.stderr, flush=True)

    reader = threading.Thread(target=stream, daemon=True)
    reader.start()
    with _RUNNING_LOCK:
        _RUNNING[proc.pid] = proc
    try:
        code = proc.wait(timeout=wall_time_limit)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # our own child's process group, by its id
        proc.wait()
        reader.join(5)
        proc.stdout.close()
        raise DEMError(f"{label} run exceeded the wall-time limit of {wall_time_limit:.0f} s ({cwd}).\n"
                       "--- last output ---\n" + "\n".join(tail)) from None
    except BaseException:  # interrupted: the engine must not outlive us
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
    finally:
        with _RUNNING_LOCK:
            _RUNNING.pop(proc.pid, None)
    reader.join(10)
    proc.stdout.close()
    info["seconds"] = time.time() - t0
    if code != 0 or info["errors"]:
        first = info["errors"][0] if info["errors"] else f"exit code {code}"
        raise DEMError(f"{label} run failed ({first}; exit code {code}; {cwd}).\n--- last output ---\n"
                       + "\n".join(tail))
    return info
