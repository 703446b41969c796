"""The whole-comparison benchmark's bookkeeping (benchmarks/bench_compare.py) and the run-time
table of a report: a resumed run's time is that of all its segments, a benchmark that ran over
several sessions is judged on its runs one after another, never on a wall time it did not have."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

from comparisons import report as R

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_compare as B  # noqa: E402

# two model runs (one after another in the driver), YADE's three and LIGGGHTS' two
RUNS = [dict(side="model", run="model, rigid walls", seconds=300.0, segments=1, untimed_segments=0),
        dict(side="model", run="model, k_w = 100", seconds=200.0, segments=1, untimed_segments=0),
        dict(side="yade", run="YADE", seconds=1000.0, segments=2, untimed_segments=0),
        dict(side="yade", run="YADE, half the rate", seconds=2000.0, segments=1, untimed_segments=0),
        dict(side="yade", run="YADE, elastic-phase damping 0.3", seconds=900.0, segments=3, untimed_segments=1),
        dict(side="liggghts", run="LIGGGHTS", seconds=1500.0, segments=1, untimed_segments=0),
        dict(side="liggghts", run="LIGGGHTS, half the rate", seconds=2500.0, segments=1, untimed_segments=0)]
SUMMARY = dict(each_run_seconds=RUNS, model_side_seconds=520.0, engines_seconds=4050.0, total_seconds=4100.0)


def test_the_chained_sums_are_the_model_runs_and_the_longest_engine():
    assert B.chained_seconds(SUMMARY) == (500.0, 1500.0 + 2500.0)  # LIGGGHTS: 4000 against YADE 3900


def test_one_session_is_judged_on_its_wall_times_and_many_on_the_chained_sums():
    one = {r["run"]: r for r in B.rows_of(SUMMARY, 1)}
    assert one["whole comparison (wall)"]["seconds"] == 4100.0
    (target,) = [r for r in one.values() if r["part"] == "target"]
    assert target["seconds"] == 520.0 and target["met"] is True
    many = B.rows_of(dict(SUMMARY, engines_seconds=None, model_side_seconds=10.0, total_seconds=20.0), 2)
    assert not [r for r in many if "(wall" in r["run"]], "a benchmark over two sessions has no wall time"
    (target,) = [r for r in many if r["part"] == "target"]
    assert target["seconds"] == 500.0 and target["met"] is True and "2 sessions" in target["run"]
    lower = {r["run"]: r["lower_bound"] for r in many if r["part"] == "run"}
    assert lower["YADE, elastic-phase damping 0.3"] and not lower["YADE"]


def test_a_benchmark_starts_empty_and_resumes_only_its_own_request(tmp_path):
    work = tmp_path / "bench"
    rec = B.start_session(work, dict(L=10, mu=0.5, engines=["yade"]), resume=False)
    assert len(rec["sessions"]) == 1
    with pytest.raises(SystemExit, match="not empty"):
        B.start_session(work, dict(L=10, mu=0.5, engines=["yade"]), resume=False)
    with pytest.raises(SystemExit, match="not of"):
        B.start_session(work, dict(L=30, mu=0.5, engines=["yade"]), resume=True)
    with pytest.raises(SystemExit, match="no stopped benchmark"):
        B.start_session(tmp_path / "other", dict(L=10, mu=0.5, engines=["yade"]), resume=True)
    assert len(B.start_session(work, dict(L=10, mu=0.5, engines=["yade"]), resume=True)["sessions"]) == 2


def test_the_run_time_table_gives_each_runs_segments_and_says_a_lower_bound():
    lines = R.closing_sections(dict(SUMMARY, engines={}, dem_waited_seconds={}), {})
    assert "| yade | YADE | 1000.0 | 2 |" in lines
    assert "| yade | YADE, elastic-phase damping 0.3 | at least 900.0 | 3 |" in lines


@pytest.mark.dem
def test_sigterm_stops_the_benchmark_and_its_engine_and_keeps_what_a_resume_needs(tmp_path):
    """A time limit or ``kill`` ends the benchmark as Ctrl-C does: the engine checkpoints and stops
    with it (no engine left running without the benchmark that waits for it), the command says how
    to go on (one line, exit 130), and the record and the engine's work folder stay for --resume."""
    import json
    import signal
    import subprocess
    import time

    from resume_helpers import children, gone

    from dem_reference.yade import ENGINE as YADE
    if not YADE.available():
        pytest.skip("YADE not installed (Debian package 'yade')")
    work = tmp_path / "bench"
    proc = subprocess.Popen([sys.executable, str(Path(B.__file__)), "--L", "10", "--mu", "0.5", "--engine", "yade",
                             "--work", str(work), "--out", str(tmp_path / "out")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(__import__("os").environ, OPENBLAS_NUM_THREADS="1"))
    try:
        engine = []
        for _ in range(1200):  # until YADE turns the wall (past the settling: its stop then checkpoints)
            engine = [p for p in children(proc.pid) if not gone(p)]
            if engine and list((work / "cache").glob("yade-*.running-*/frames/frame_00001.npz")):
                break
            time.sleep(0.05)
        assert proc.poll() is None and engine, "the benchmark ended before YADE turned the wall: no test"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    lines = [ln for ln in err.splitlines() if ln.startswith("bench_compare")]
    assert proc.returncode == 130 and len(lines) == 1, err[-3000:]
    assert "--resume" in lines[0] and str(work) in lines[0], lines[0]
    assert all(gone(p) for p in engine), "YADE outlived the benchmark"
    assert json.loads((work / B.MARK).read_text())["request"]["engines"] == ["yade"]
    assert list((work / "cache").glob("yade-*.running-*")), "the engine's work folder is gone: nothing to resume"
    assert not (tmp_path / "out").exists()  # no CSV of a benchmark that did not finish
