"""Run a scene's YADE script headless: one thread, no network port, a wall-time limit, loud
failures, and a cache keyed on everything that determines the result.

``run(scene, protocol, cache_dir)`` returns the directory holding ``meta.json``,
``history.csv``, ``snap_*.npz`` and the ``scene.py`` that produced them.
"""
from __future__ import annotations

import collections
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from linmodel.scene import Scene

from .protocol import Protocol
from .yade_script import script_text

LAUNCHER = Path(__file__).with_name("_launcher.py")
DEBIAN_PYTHON = os.environ.get("DEM_YADE_PYTHON", "/usr/bin/python3")
STOCK_YADE = os.environ.get("DEM_YADE", "/usr/bin/yade")
DEFAULT_CACHE = Path(os.environ.get("DEM_CACHE", Path.home() / ".cache" / "kitsunezaki-dem"))
TAIL_LINES = 40


class DEMError(RuntimeError):
    """A DEM run that failed: the message says why and ends with the engine's last output."""


def yade_available() -> bool:
    return Path(STOCK_YADE).exists() and Path(DEBIAN_PYTHON).exists()


def run_key(scene: Scene, protocol: Protocol, text: str | None = None) -> str:
    """Hash of scene, protocol and the script text: any change of either gives a new key."""
    text = script_text(scene, protocol) if text is None else text
    blob = json.dumps({"scene": scene.to_dict(), "protocol": protocol.to_dict(), "script": text},
                      sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def result_dir(scene: Scene, protocol: Protocol, cache_dir=None) -> Path:
    # absolute: the engine runs in its own working directory, so a relative cache would dangle
    cache_dir = (Path(cache_dir) if cache_dir is not None else DEFAULT_CACHE).resolve()
    return cache_dir / f"yade-L{scene.L}-{run_key(scene, protocol)}"


def check_results(path: Path, protocol: Protocol) -> dict:
    """The meta of a complete run, or DEMError naming what is missing."""
    meta_file = Path(path) / "meta.json"
    if not meta_file.exists():
        raise DEMError(f"no meta.json in {path}: the run did not finish")
    meta = json.loads(meta_file.read_text())
    if meta.get("status") != "done":
        raise DEMError(f"run in {path} has status {meta.get('status')!r}")
    have = {round(s["theta"], 9) for s in meta["snapshots"] if (Path(path) / s["file"]).exists()}
    missing = [t for t in protocol.snapshot_thetas() if round(t, 9) not in have]
    if missing:
        raise DEMError(f"snapshots at theta {missing} never arrived in {path}")
    if not (Path(path) / "history.csv").exists():
        raise DEMError(f"no history.csv in {path}")
    return meta


def cached_result(scene: Scene, protocol: Protocol, cache_dir=None) -> Path | None:
    """The directory of a complete earlier run of exactly this request, else None."""
    path = result_dir(scene, protocol, cache_dir)
    try:
        check_results(path, protocol)
    except DEMError:
        return None
    return path


def _stream(proc, tail, progress, t0):
    for line in proc.stdout:
        line = line.rstrip("\n")
        tail.append(line)
        if progress and (line.startswith("PROGRESS") or line.startswith("SETTLED")
                         or line.startswith("DONE")):
            print(f"[yade {time.time() - t0:7.1f}s] {line}", file=sys.stderr, flush=True)


def execute(script: Path, out_dir: Path, *, wall_time_limit: float, progress: bool = True,
            command=None) -> float:
    """Run ``script`` with our launcher (or ``command``) and return the wall time in seconds;
    DEMError on a non-zero exit or a timeout, with the last output lines."""
    cmd = command or [DEBIAN_PYTHON, str(LAUNCHER), str(script), f"out={out_dir}"]
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONUNBUFFERED="1")
    env.pop("DISPLAY", None)
    tail = collections.deque(maxlen=TAIL_LINES)
    t0 = time.time()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env, cwd=str(out_dir), start_new_session=True)
    reader = threading.Thread(target=_stream, args=(proc, tail, progress, t0), daemon=True)
    reader.start()
    try:
        code = proc.wait(timeout=wall_time_limit)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # our own child's group, by its id
        proc.wait()
        reader.join(5)
        proc.stdout.close()
        raise DEMError(f"YADE run exceeded the wall-time limit of {wall_time_limit:.0f} s "
                       f"({script}).\n--- last output ---\n" + "\n".join(tail)) from None
    reader.join(5)
    proc.stdout.close()
    if code != 0:
        raise DEMError(f"YADE run failed with exit code {code} ({script}).\n--- last output ---\n"
                       + "\n".join(tail))
    return time.time() - t0


def run(scene: Scene, protocol: Protocol | None = None, cache_dir=None, *, progress: bool = True,
        force: bool = False) -> Path:
    """Run (or reuse) the DEM experiment of ``scene`` under ``protocol``; the result directory."""
    protocol = protocol or Protocol()
    if not yade_available():
        raise DEMError(f"YADE not found ({STOCK_YADE}, {DEBIAN_PYTHON}): apt-get install -y yade")
    text = script_text(scene, protocol)
    final = result_dir(scene, protocol, cache_dir)
    if not force and cached_result(scene, protocol, cache_dir) is not None:
        if progress:
            print(f"[yade] cached: {final}", file=sys.stderr, flush=True)
        return final
    final.parent.mkdir(parents=True, exist_ok=True)
    work = final.with_name(final.name + f".running-{os.getpid()}")
    if work.exists():
        shutil.rmtree(work)
    work.mkdir()
    script = work / "scene.py"
    script.write_text(text)
    (work / "request.json").write_text(json.dumps(
        {"scene": scene.to_dict(), "protocol": protocol.to_dict(), "key": run_key(scene, protocol, text)},
        indent=1, sort_keys=True))
    seconds = execute(script, work, wall_time_limit=protocol.wall_time_limit, progress=progress)
    try:
        meta = check_results(work, protocol)
    except DEMError as e:
        raise DEMError(f"{e} (work directory kept: {work})") from None
    _check_history(work, protocol)
    meta["wall_seconds"] = seconds
    (work / "meta.json").write_text(json.dumps(meta, indent=1, sort_keys=True))
    if final.exists():
        shutil.rmtree(final)
    work.rename(final)  # publish only complete results
    return final


def _check_history(path: Path, protocol: Protocol):
    """The script checks its bounds as it goes; this re-checks what it wrote."""
    import numpy as np

    h = np.genfromtxt(path / "history.csv", delimiter=",", names=True)
    h = np.atleast_1d(h)
    if not np.all(np.isfinite(h["unbalanced"])) or not np.all(np.isfinite(h["kinetic"])):
        raise DEMError(f"history in {path} has non-finite values: unstable run")
    if h["theta"][-1] < protocol.theta_end - 1e-9:
        raise DEMError(f"history in {path} ends at theta {h['theta'][-1]}, expected {protocol.theta_end}")
    if (h["unbalanced"][1:] > protocol.max_unbalanced).any():
        raise DEMError(f"unbalanced force over {protocol.max_unbalanced} in {path}: unstable run")


def run_stock_yade(script, out_dir, *, wall_time_limit: float = 600.0, progress: bool = False) -> float:
    """Run a generated script with the stock launcher ``yade -n -x`` (it opens network ports:
    for checking that the script stands alone, not for production runs)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cmd = [STOCK_YADE, "-n", "-x", "-j1", str(Path(script).resolve()), f"out={out_dir.resolve()}"]
    return execute(Path(script), out_dir, wall_time_limit=wall_time_limit, progress=progress,
                   command=cmd)
