"""Run an engine as a child process: one thread, no display, the last lines of its output kept
for the error message, its marker lines shown as progress, and the limits of ``RunLimits``: a
stall (no progress line for a while), an optional total time, checkpoints asked for on a
schedule. A run stopped by a limit or by ``stop_running`` is first asked to checkpoint and stop,
then sent SIGTERM, then killed; its work folder stays for a resume."""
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

from .limits import RunLimits

TAIL_LINES = 40
# after SIGTERM, how long an engine may take to end before it is killed
TERM_SECONDS = 10.0
# Engines started by ``execute`` and still running (several at once when runs go side by side
# in threads): ``stop_running`` and ``kill_running`` reach exactly these.
_RUNNING: dict = {}
_RUNNING_LOCK = threading.Lock()
# how many times ``stop_running`` was called, and why last: a run that waits for another
# process's run of the same request has no engine of its own to stop, so it watches this
_STOPS = {"count": 0, "reason": ""}


class DEMError(RuntimeError):
    """A DEM run that failed: the message says why and ends with the engine's last output."""


INTERRUPTED = "it was interrupted"  # the reason of a run stopped by Ctrl-C or SIGTERM to its command


class RunStopped(DEMError):
    """A run stopped before its end (a limit, a signal, or ``stop_running``): its work folder is
    kept (``work``), with the theta of its last checkpoint (``theta``, None: none yet)."""

    def __init__(self, message, work=None, theta=None, reason=""):
        super().__init__(message)
        self.work, self.theta, self.reason = work, theta, reason


class Interrupted(Exception):
    """Raised by ``execute`` when it stopped the engine; ``engine.run`` turns it into RunStopped."""

    def __init__(self, reason: str, tail: str, stopped_cleanly: bool):
        super().__init__(reason)
        self.reason, self.tail, self.stopped_cleanly = reason, tail, stopped_cleanly


def _signal_group(proc, sig) -> None:
    try:
        os.killpg(proc.pid, sig)  # our own child's process group, by its id
    except ProcessLookupError:
        pass


def interrupt_on_sigterm():
    """Make SIGTERM to this process what ^C is (the engines checkpoint and stop), so that killing
    a command does not leave its engines running on their own."""
    def handler(signum, frame):
        raise KeyboardInterrupt
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, handler)


def kill_running() -> int:
    """Kill every engine ``execute`` started that is still running (their own process groups,
    by id); how many."""
    with _RUNNING_LOCK:
        runs = list(_RUNNING.values())
    for r in runs:
        if r.proc.poll() is None:
            _signal_group(r.proc, signal.SIGKILL)
    return len(runs)


def stop_running(reason: str = "asked to stop") -> list:
    """Ask every engine ``execute`` started to checkpoint and stop (each one's ``execute`` does
    it, and raises ``Interrupted``); the labels of those asked. Does not wait."""
    with _RUNNING_LOCK:
        runs = list(_RUNNING.values())
        _STOPS["count"] += 1
        _STOPS["reason"] = reason
    for r in runs:
        r.stop_reason = r.stop_reason or reason
    return [r.label for r in runs]


def stops() -> tuple:
    """(how many times ``stop_running`` was called, the last reason): a waiting run compares the
    count with the one it started at."""
    with _RUNNING_LOCK:
        return _STOPS["count"], _STOPS["reason"]


class _Run:
    """One engine process, its output reader and what its limits watch."""

    def __init__(self, proc, label, progress_prefixes):
        self.proc, self.label = proc, label
        self.progress_prefixes = tuple(progress_prefixes)
        self.tail = collections.deque(maxlen=TAIL_LINES)
        self.last_progress = time.time()
        self.last_progress_line = ""
        self.stop_reason = ""

    def saw(self, line: str):
        self.tail.append(line)
        if not self.progress_prefixes or line.startswith(self.progress_prefixes):
            self.last_progress = time.time()
            self.last_progress_line = line

    def tail_text(self) -> str:
        return "\n".join(self.tail)


def _stop(run: _Run, request_checkpoint, grace: float) -> bool:
    """Ask for a checkpoint and a stop, wait up to ``grace`` seconds, then SIGTERM, then kill;
    whether the engine ended by itself."""
    if request_checkpoint is not None and grace > 0:
        try:
            request_checkpoint(True)
        except OSError:
            pass
        try:
            run.proc.wait(timeout=grace)
            return True
        except subprocess.TimeoutExpired:
            pass
    _signal_group(run.proc, signal.SIGTERM)
    try:
        run.proc.wait(timeout=TERM_SECONDS)
        return request_checkpoint is None
    except subprocess.TimeoutExpired:
        _signal_group(run.proc, signal.SIGKILL)
        run.proc.wait()
        return False


def execute(cmd, cwd: Path, *, label: str, limits: RunLimits | None = None, env: dict | None = None,
            progress: bool = True, progress_prefixes=(), error_prefixes=(), markers=None,
            request_checkpoint=None) -> dict:
    """Run ``cmd`` in ``cwd``; DEMError on a non-zero exit or an error line (one starting with any
    of ``error_prefixes``), with the last output lines; ``Interrupted`` when a limit or
    ``stop_running`` stopped it. ``request_checkpoint(stop)`` asks the engine for a checkpoint
    (every ``limits.checkpoint_minutes``, and before a stop). Returns ``seconds``, ``errors`` and,
    per ``markers`` (name -> prefix), the time the line was first seen (``{name}_seconds``) and
    its ``key=value`` fields (``{name}_fields``)."""
    limits = limits or RunLimits()
    full_env = infra.thread_env(1)
    full_env["PYTHONUNBUFFERED"] = "1"
    full_env.update(env or {})
    full_env.pop("DISPLAY", None)
    info = {"errors": []}
    markers = markers or {}
    t0 = time.time()
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=full_env,
                                cwd=str(cwd), start_new_session=True)
    except OSError as e:
        raise DEMError(f"could not start {label} ({' '.join(map(str, cmd))}): {e}") from None
    run = _Run(proc, label, progress_prefixes)

    def stream():
        for raw in proc.stdout:
            line = raw.decode(errors="replace").rstrip("\n").replace("\0", "")
            run.saw(line)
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
        _RUNNING[proc.pid] = run
    every = limits.checkpoint_minutes * 60.0
    next_checkpoint = t0 + every
    reason = ""
    try:
        while True:
            try:
                code = proc.wait(timeout=0.5)
                break
            except subprocess.TimeoutExpired:
                pass
            now = time.time()
            if run.stop_reason:
                reason = run.stop_reason
            elif limits.time_limit is not None and now - t0 > limits.time_limit:
                reason = f"it reached the time limit of {limits.time_limit:g} s (--time-limit)"
            elif now - run.last_progress > limits.stall_minutes * 60.0:
                reason = (f"it printed no progress line for {limits.stall_minutes:g} min (--stall-minutes); "
                          f"last: {run.last_progress_line or 'none'}")
            if reason:
                # a silent engine will not answer a request: only SIGTERM, then kill
                stalled = reason.startswith("it printed no progress")
                clean = _stop(run, None if stalled else request_checkpoint, 0.0 if stalled else limits.stop_seconds)
                reader.join(5)
                raise Interrupted(reason, run.tail_text(), clean)
            if request_checkpoint is not None and now >= next_checkpoint:
                next_checkpoint = now + every
                try:
                    request_checkpoint(False)
                except OSError:
                    pass
    except KeyboardInterrupt:  # interrupted: the engine checkpoints and stops; a second ^C kills it
        try:
            clean = _stop(run, request_checkpoint, limits.stop_seconds)
        except BaseException:
            _signal_group(proc, signal.SIGKILL)
            proc.wait()
            raise
        reader.join(5)
        raise Interrupted(INTERRUPTED, run.tail_text(), clean) from None
    except Interrupted:
        raise
    except BaseException:
        _signal_group(proc, signal.SIGKILL)
        proc.wait()
        raise
    finally:
        with _RUNNING_LOCK:
            _RUNNING.pop(proc.pid, None)
        if proc.poll() is not None:
            reader.join(10)
            proc.stdout.close()
    info["seconds"] = time.time() - t0
    info["exit_code"] = code
    if "stopped_seconds" in info:
        raise Interrupted(run.stop_reason or "it stopped after a checkpoint (SIGTERM or a stop request)",
                          run.tail_text(), True)
    if code != 0 or info["errors"]:
        first = f"{info['errors'][0]}; " if info["errors"] else ""
        raise DEMError(f"{label} run failed ({first}exit code {code}; {cwd}).\n--- last output ---\n"
                       + run.tail_text())
    return info
