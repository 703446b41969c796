"""Limits, cache keys and full disks on the DEM side, mostly without an engine: a stall stops a
silent engine and keeps its folder for a resume, the cache key hashes the post-processing code
and nothing else of the code, and a full disk leaves no truncated file where a complete one is
expected (real ENOSPC: a small tmpfs in a private mount namespace)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from standin_engine import StandInEngine

import dem_reference
from dem_reference import Protocol, RunLimits, RunStopped
from linmodel import Scene

REPO = Path(__file__).resolve().parents[1]

# prints one progress line, says it checkpointed at theta = 1.25, then goes silent
SILENT = """echo PROGRESS started
mkdir -p checkpoint
echo 1.25 > checkpoint/theta
exec sleep 120
"""


class SilentEngine(StandInEngine):
    name, title = "silent", "SILENT"
    progress_prefixes = ("PROGRESS",)

    def __init__(self):
        self.resumed = []

    def inputs(self, scene, protocol, options):
        return {"run.sh": SILENT}

    def command(self, work, options, resume=None):
        return ["sh", str(work / "run.sh")]

    def checkpoint(self, work):
        f = Path(work) / "checkpoint" / "theta"
        return {"theta": float(f.read_text())} if f.is_file() else None

    def prepare_resume(self, work, checkpoint):
        self.resumed.append((work, checkpoint))


def test_the_stall_limit_stops_a_silent_engine_and_keeps_its_folder(tmp_path):
    """No progress line for --stall-minutes: the engine is stopped at once (SIGTERM, then kill),
    its folder stays with its checkpoint, the message says so and how to resume, and the same
    request takes that folder over and resumes from the checkpoint."""
    eng = SilentEngine()
    limits = RunLimits(stall_minutes=0.02, checkpoint_minutes=10.0)
    t0 = time.time()
    with pytest.raises(RunStopped) as e:
        dem_reference.run(eng, Scene(L=6), Protocol(theta_end=1.0, snapshots=()), cache_dir=tmp_path,
                          progress=False, limits=limits)
    assert time.time() - t0 < 30
    first = str(e.value).splitlines()[0]
    assert "no progress line for 0.02 min (--stall-minutes)" in first and "last: PROGRESS started" in first, first
    assert "checkpointed at theta = 1.25" in first and "rerun the same command" in first, first
    work = e.value.work
    assert work.is_dir() and e.value.theta == 1.25 and not dem_reference.process._RUNNING
    with pytest.raises(RunStopped):
        dem_reference.run(eng, Scene(L=6), Protocol(theta_end=1.0, snapshots=()), cache_dir=tmp_path,
                          progress=False, limits=limits)
    assert eng.resumed == [(work, {"theta": 1.25})]


def _live_twin(tmp_path, eng, scene, prot, theta):
    """Another process's run of the same request, under way: its work folder with a checkpoint at
    ``theta`` and a live process working in it (as an engine does); (folder, process)."""
    final = dem_reference.result_dir(eng, scene, prot, cache_dir=tmp_path)
    twin = final.with_name(f"{final.name}.running-999999999")
    eng.write_inputs(scene, prot, eng.Options(), twin)
    (twin / "checkpoint").mkdir(parents=True)
    (twin / "checkpoint" / "theta").write_text(str(theta))
    return twin, subprocess.Popen(["sleep", "120"], cwd=twin)


def _run_in_thread(eng, scene, prot, tmp_path, limits):
    out = {}

    def go():
        try:
            out["path"] = dem_reference.run(eng, scene, prot, cache_dir=tmp_path, progress=False, limits=limits)
        except Exception as e:  # the test looks at it
            out["error"] = e
    th = threading.Thread(target=go)
    th.start()
    return th, out


def test_a_request_waits_for_a_live_run_of_the_same_request_and_then_takes_over_its_checkpoint(tmp_path,
                                                                                               monkeypatch):
    """Two commands sharing a cache ask for the same run: the second waits while the first is alive
    (it starts no engine beside it), and when the first dies it resumes from the first's checkpoint."""
    monkeypatch.setattr(dem_reference.engine, "TWIN_POLL_SECONDS", 0.05)
    eng, scene, prot = SilentEngine(), Scene(L=6), Protocol(theta_end=1.0, snapshots=())
    twin, proc = _live_twin(tmp_path, eng, scene, prot, 0.5)
    th, out = _run_in_thread(eng, scene, prot, tmp_path, RunLimits(stall_minutes=0.02, checkpoint_minutes=10.0))
    try:
        time.sleep(1.5)
        assert th.is_alive() and not eng.resumed and not dem_reference.process._RUNNING
        assert sorted(p.name for p in tmp_path.iterdir()) == [twin.name]  # no second work folder
    finally:
        proc.kill()
        proc.wait()
    th.join(60)
    assert not th.is_alive()
    assert isinstance(out.get("error"), RunStopped) and "--stall-minutes" in str(out["error"])
    assert [ck for _, ck in eng.resumed] == [{"theta": 0.5}]


def test_a_stop_while_waiting_for_another_run_stops_the_wait_and_leaves_that_run_alone(tmp_path, monkeypatch):
    monkeypatch.setattr(dem_reference.engine, "TWIN_POLL_SECONDS", 0.05)
    eng, scene, prot = SilentEngine(), Scene(L=6), Protocol(theta_end=1.0, snapshots=())
    twin, proc = _live_twin(tmp_path, eng, scene, prot, 0.5)
    try:
        th, out = _run_in_thread(eng, scene, prot, tmp_path, RunLimits())
        time.sleep(0.5)
        dem_reference.process.stop_running("a test asked")
        th.join(30)
        assert not th.is_alive()
        e = out.get("error")
        assert isinstance(e, RunStopped) and e.work is None and e.theta is None, out
        assert "while waiting for another run of the same request" in str(e) and "a test asked" in str(e), e
        assert proc.poll() is None and (twin / "checkpoint" / "theta").read_text() == "0.5" and not eng.resumed
    finally:
        proc.kill()
        proc.wait()


def _keys(root: Path) -> dict:
    """Each registered engine's result folder name for one request, computed by the code in ``root``."""
    code = ("import json, dem_reference as d; from linmodel import Scene; "
            "print(json.dumps({n: d.result_dir(e, Scene(L=6), d.Protocol(theta_end=1.0, snapshots=(1.0,)), "
            "cache_dir='/nonexistent').name for n, e in d.ENGINES.items()}))")
    p = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=300,
                       env=dict(os.environ, PYTHONPATH=f"{root}{os.pathsep}{REPO}", OPENBLAS_NUM_THREADS="1"))
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def _edit(root: Path, rel: str, old: str, new: str):
    f = root / "dem_reference" / rel
    text = f.read_text()
    assert old in text, (rel, old)
    f.write_text(text.replace(old, new, 1))


def test_a_changed_post_processing_file_gives_a_new_key_and_a_changed_cli_text_does_not(tmp_path):
    """The cache key hashes the code that turns raw output into the result (frames, fileformat,
    geometry, each engine's collect module): editing it gives new keys; editing the CLI's help,
    an option's help or an engine module's comments reuses the results."""
    def copy(name):
        root = tmp_path / name
        shutil.copytree(REPO / "dem_reference", root / "dem_reference", ignore=shutil.ignore_patterns("__pycache__"))
        return root

    base = _keys(copy("base"))
    assert set(base) == set(dem_reference.ENGINES)
    texts = copy("texts")
    _edit(texts, "__main__.py", "rerun even if cached", "run again even if a result is cached")
    _edit(texts, "limits.py", "minutes of wall time between", "wall-time minutes between")
    _edit(texts, "options.py", "also write the engine's own VTK files", "write the engine's VTK files too")
    for name in dem_reference.ENGINES:
        _edit(texts, f"{name}/__init__.py", '"""', '"""(edited) ')
    assert _keys(texts) == base
    one = next(iter(dem_reference.ENGINES))
    collect = copy("collect")
    (collect / "dem_reference" / one / "collect.py").write_text(
        (collect / "dem_reference" / one / "collect.py").read_text() + "\n# an edit of the post-processing\n")
    changed = _keys(collect)
    assert changed[one] != base[one] and all(changed[n] == base[n] for n in base if n != one)
    shared = copy("frames")
    _edit(shared, "frames.py", "NEAR_LIMIT = 0.03", "NEAR_LIMIT = 0.04")
    assert all(v != base[n] for n, v in _keys(shared).items())


# --- full disks: a tmpfs of a few pages in a mount namespace of its own -------------------------------
def _small_disk_available() -> str | None:
    if shutil.which("unshare") is None:
        return "needs unshare (util-linux)"
    p = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"], capture_output=True,
                       text=True)
    return None if p.returncode == 0 else f"cannot mount a tmpfs in a mount namespace: {p.stderr.strip()}"


NO_SMALL_DISK = _small_disk_available()


def on_small_disk(mount: Path, kib: int, cmd: list, after: str = "true"):
    """Run ``cmd`` with a tmpfs of ``kib`` KiB mounted at ``mount`` (in a private mount namespace:
    gone with the command), then the shell command ``after`` (it sees the tmpfs too)."""
    mount.mkdir(parents=True, exist_ok=True)
    script = f'mount -t tmpfs -o size={kib}k tmpfs "$0" && "$@"; code=$?; {after}; exit $code'
    return subprocess.run(["unshare", "-m", "sh", "-c", script, str(mount), *cmd], capture_output=True, text=True,
                          timeout=600, env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))


COPY_INTO = """import json, os, sys
from pathlib import Path
from dem_reference.__main__ import copy_result
from linmodel.outdir import OutputFolder
src, out = Path(sys.argv[1]), Path(sys.argv[2])
try:
    with OutputFolder(out, "dem_reference run") as folder:
        copy_result(src, folder)
    err = None
except OSError as e:
    err = e.errno
left = sorted(str(p.relative_to(out)) for p in out.rglob("*")
              if p.is_file() and p.name not in (".kitsunezaki-output.json", ".kitsunezaki-output.lock"))
print(json.dumps(dict(errno=err, left=left)))
"""


@pytest.mark.skipif(NO_SMALL_DISK is not None, reason=NO_SMALL_DISK or "")
def test_a_full_disk_while_copying_a_result_leaves_no_truncated_file(tmp_path):
    """ENOSPC half way through copying a result to --out: every file was written under a temporary
    name (renamed only when whole), and what was copied before the failure is removed."""
    src = tmp_path / "result"
    (src / "sub").mkdir(parents=True)
    for name in ("a.bin", "b.bin", "sub/c.bin"):
        (src / name).write_bytes(os.urandom(40_000))
    p = on_small_disk(tmp_path / "disk", 64, [sys.executable, "-c", COPY_INTO, str(src), str(tmp_path / "disk" / "out")])
    assert p.returncode == 0, p.stderr
    got = json.loads(p.stdout)
    assert got == {"errno": 28, "left": []}, got


@pytest.mark.dem
@pytest.mark.skipif(NO_SMALL_DISK is not None, reason=NO_SMALL_DISK or "")
@pytest.mark.skipif(not dem_reference.ENGINES[dem_reference.DEFAULT_ENGINE].available(),
                    reason=dem_reference.ENGINES[dem_reference.DEFAULT_ENGINE].missing())
def test_a_full_disk_during_run_out_is_one_line_and_leaves_no_truncated_file(tmp_path):
    """dem_reference run --out into a folder on a full disk: exit status 1, one line that says
    the copy failed and where the result stays, and nothing of it in the folder."""
    cmd = [sys.executable, "-m", "dem_reference", "run", "--L", "6", "--theta-end", "1", "--snapshots", "1",
           "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "disk" / "out")]
    p = on_small_disk(tmp_path / "disk", 24, cmd, after='find "$0/out" -type f ! -name .kitsunezaki-output.json ! -name .kitsunezaki-output.lock')
    lines = [ln for ln in p.stderr.splitlines() if ln.strip() and not ln.startswith("[")]
    assert p.returncode == 1 and len(lines) == 1, p.stderr
    assert "could not copy the result" in lines[0] and "No space left on device" in lines[0], lines[0]
    assert "it stays in" in lines[0] and str(tmp_path / "cache") in lines[0]
    assert p.stdout.strip() == "", p.stdout  # no file of the result in --out


def test_a_dump_cut_short_is_an_error_not_fewer_contacts(tmp_path):
    """LIGGGHTS does not check its writes: a dump cut short by a full disk must not read as a
    frame with fewer contacts."""
    from dem_reference.frames import FrameError
    from dem_reference.liggghts.collect import read_dump

    head = "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ENTRIES\n3\nITEM: BOX BOUNDS ff ff pp\n0 1\n0 1\n0 1\nITEM: ENTRIES a b\n"
    whole = tmp_path / "whole.txt"
    whole.write_text(head + "1 2\n3 4\n5 6\n")
    assert read_dump(whole, 2).shape == (3, 2)
    for cut in (head + "1 2\n3 4\n", head + "1 2\n3 4\n5", head[:40]):
        (tmp_path / "cut.txt").write_text(cut)
        with pytest.raises(FrameError, match="cut short|no header"):
            read_dump(tmp_path / "cut.txt", 2)
