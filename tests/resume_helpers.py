"""Killing a real engine run at a random moment after its first checkpoint (the command and the
engine, SIGKILL: nothing gets to clean up), rerunning the same command, and comparing the resumed
result with an uninterrupted one bit for bit: every array of every snapshot, the history, and so
the per-contact N and T, the slip and every history column the comparison reads
(test_dem_engines.py runs it for every registered engine)."""
from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from dem_reference import load
from dem_reference.mapping import dem_fields
from linmodel.operators import build_operators

# L = 10 to theta = 3 (as test_dem_engines' run10, the uninterrupted reference): the wall turns
# for a few seconds, long enough to be killed in
REQUEST = ["--L", "10", "--theta-end", "3", "--snapshots", "1,3"]
CHECKPOINT_MINUTES = "0.005"  # 0.3 s: many checkpoints in a short run


def cli(engine, cache: Path, request=REQUEST, checkpoint_minutes=CHECKPOINT_MINUTES):
    return [sys.executable, "-m", "dem_reference", "run", "--engine", engine.name, *request, "--cache", str(cache),
            "--checkpoint-minutes", checkpoint_minutes]


def children(pid: int) -> list:
    """The processes whose parent is ``pid`` (the engine runs in a session of its own)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def gone(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


def wait_for_checkpoint(engine, cache: Path, proc, timeout=240.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        for work in cache.glob("*.running-*"):
            ck = engine.checkpoint(work)
            if ck is not None:
                return work, ck
        if proc.poll() is not None:
            pytest.fail(f"{engine.title} ended before its first checkpoint: {proc.communicate()[1][-2000:]}")
        time.sleep(0.05)
    pytest.fail(f"no checkpoint from {engine.title} within {timeout} s")


def assert_same_result(a: Path, b: Path):
    ra, rb = load(a), load(b)
    assert (a / "history.csv").read_bytes() == (b / "history.csv").read_bytes(), "history columns differ"
    assert [s["theta"] for s in ra.meta["snapshots"]] == [s["theta"] for s in rb.meta["snapshots"]]
    for s in ra.meta["snapshots"]:
        za, zb = np.load(a / s["file"]), np.load(b / s["file"])
        assert sorted(za.files) == sorted(zb.files)
        for k in za.files:
            assert np.array_equal(za[k], zb[k], equal_nan=True), f"{s['file']}: {k} differs"
    ops = build_operators(ra.scene)
    for theta in ra.thetas:
        ca, cb = ra.contacts(theta), rb.contacts(theta)
        for col in ("Fn", "Ft", "sliding"):
            assert ca[col].equals(cb[col]), (theta, col)
        fa, fb = dem_fields(ra, theta, ops), dem_fields(rb, theta, ops)
        for k in fa:
            assert np.array_equal(np.asarray(fa[k]), np.asarray(fb[k]), equal_nan=True), (theta, k)


def kill_and_resume(engine, cache: Path, reference: Path, request=REQUEST, checkpoint_minutes=CHECKPOINT_MINUTES,
                    max_delay=1.0, timeout=240.0):
    """Start the request, kill it (the command and the engine) at a random moment up to
    ``max_delay`` seconds after its first checkpoint, rerun it; assert it resumed and equals
    ``reference`` bit for bit."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    command = cli(engine, cache, request, checkpoint_minutes)
    for attempt in range(3):
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        work, first = wait_for_checkpoint(engine, cache, proc, timeout)
        delay = random.uniform(0.0, max_delay / 2 ** attempt)
        time.sleep(delay)
        assert proc.poll() is None, f"{engine.title} finished before the kill ({delay:.2f} s after theta {first['theta']})"
        victims = [proc.pid, *children(proc.pid)]
        if len(victims) > 1 or attempt == 2:
            break
        # the engine ended within the delay (a loaded machine) and the command is reading its
        # output: no crash to test; start again from nothing, with a shorter delay
        proc.kill()
        proc.communicate()
        shutil.rmtree(cache)
    for pid in victims:  # the command and its engine, as a crash would
        os.kill(pid, signal.SIGKILL)
    proc.communicate()
    for pid in victims[1:]:
        while not gone(pid):
            time.sleep(0.05)
    assert len(victims) > 1, "the engine process was not found: the kill would not be a crash"
    kept = engine.checkpoint(work)
    theta_end = float(request[request.index("--theta-end") + 1])
    assert kept is not None and kept["theta"] < theta_end, kept

    t_again = time.monotonic()
    again = subprocess.run(command, capture_output=True, text=True, timeout=3 * 3600, env=env)
    t_again = time.monotonic() - t_again
    assert again.returncode == 0, again.stderr[-3000:]
    assert "resuming" in again.stderr, again.stderr[-2000:]
    resumed = Path(json.loads(again.stdout)["path"])
    assert resumed.name == reference.name  # the same request: the same cache key
    meta = load(resumed).meta
    assert meta["resumed_from_theta"] and meta["resumed_from_theta"][0] >= first["theta"], meta["resumed_from_theta"]
    # the killed segment could not note its time: the run's time is the resume's, said to be a lower bound
    assert meta["wall_seconds_untimed_segments"] == 1, meta
    assert 0 < meta["wall_seconds"] <= t_again, (meta["wall_seconds"], t_again)
    assert not list(cache.glob("*.running-*")), "the taken-over work folder was published, none is left"
    assert not list(resumed.rglob("checkpoint")), "checkpoints are no part of the result"
    assert_same_result(reference, resumed)


def terminate_gracefully(engine, cache: Path):
    """SIGTERM to the command once the engine has checkpointed: the command asks the engine to
    checkpoint and stop, exits 130 (as Ctrl-C) saying where the work is kept and how to resume, and leaves no
    engine process behind; the kept checkpoint is at least as far as the one seen. The same command then
    finishes the run, whose time is that of both segments, each within what this test's clock saw."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    t0 = time.monotonic()
    proc = subprocess.Popen(cli(engine, cache), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    work, first = wait_for_checkpoint(engine, cache, proc)
    t_seen = time.monotonic()
    engines = children(proc.pid)
    t_signal = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    t_first = time.monotonic() - t0
    lines = [ln for ln in err.splitlines() if not ln.startswith("[")]
    assert proc.returncode == 130, err[-3000:]
    assert "it was interrupted" in lines[0] and "rerun the same command" in lines[0], lines[0]
    assert all(gone(pid) for pid in engines), "the engine outlived its command"
    kept = engine.checkpoint(work)
    assert kept is not None and kept["theta"] >= first["theta"] and f"theta = {kept['theta']:.6g}" in lines[0]
    (stopped,) = json.loads((work / "segments.json").read_text())
    # it ran from before the checkpoint seen until the signal, and within the command's life
    assert t_signal - t_seen <= stopped["seconds"] <= t_first, (stopped, t_signal - t_seen, t_first)
    t1 = time.monotonic()
    again = subprocess.run(cli(engine, cache), capture_output=True, text=True, timeout=3600, env=env)
    t_second = time.monotonic() - t1
    assert again.returncode == 0 and "resuming" in again.stderr, again.stderr[-3000:]
    meta = load(Path(json.loads(again.stdout)["path"])).meta
    assert "wall_seconds_untimed_segments" not in meta and len(meta["resumed_from_theta"]) == 1, meta
    assert stopped["seconds"] < meta["wall_seconds"] <= stopped["seconds"] + t_second, (meta["wall_seconds"], t_second)
