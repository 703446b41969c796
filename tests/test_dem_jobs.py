"""``--dem-jobs``: every engine's runs and variants as one pool of DEM processes. The runs here are
stand-ins that sleep and record when they ran (``dem_reference.run`` replaced), so what is checked
is the schedule itself: what overlaps, the order of the results, and what a failure does."""
import dataclasses
import threading
import time

import pytest

import dem_reference
from comparisons.driver import start_engines
from dem_reference.process import RunStopped
from linmodel import Scene
from linmodel.scene import SceneError

SLEEP = 0.4


class Fake:
    """An engine with a reference run and two variants (half the rate first, the slowest)."""

    def __init__(self, name):
        self.name, self.title = name, name.upper()

    def uncertainty_variants(self, protocol, options):
        return [("other damping", protocol, options), ("half the rate", dataclasses.replace(protocol, rate=protocol.rate / 2),
                                                       options)]


@pytest.fixture
def record(monkeypatch):
    """dem_reference.run replaced by a sleep: (engine, rate, start, end) of every run; a run of
    the engine named in ``record.fail`` raises."""
    log, lock = [], threading.Lock()

    def run(eng, scene, prot, opts, cache, progress=True, limits=None):
        t0 = time.perf_counter()
        time.sleep(0 if eng.name in getattr(run, "cached", ()) else SLEEP)
        with lock:
            log.append((eng.name, prot.rate, t0, time.perf_counter()))
        if eng.name == getattr(run, "fail", None):
            raise dem_reference.DEMError(f"{eng.name} failed on purpose")
        return f"/cache/{eng.name}-{prot.rate:g}"

    monkeypatch.setattr(dem_reference, "run", run)
    return run, log


def _start(engines, jobs, ended=None):
    prot = dem_reference.Protocol(theta_end=3.0, snapshots=(1.0, 2.0, 3.0))
    return start_engines(Scene(L=10), engines, {e.name: prot for e in engines}, {}, "/nowhere", False,
                         jobs=jobs, ended=ended)


def _overlap(a, b):
    return a[2] < b[3] and b[2] < a[3]


def test_by_default_each_engine_runs_its_variants_one_after_another(record):
    _, log = record
    engines = [Fake("a"), Fake("b")]
    futures = _start(engines, None)
    res = {n: f.result(timeout=30) for n, f in futures.items()}
    assert [r[0] for r in res["a"]] == ["A", "A, other damping", "A, half the rate"]
    for name in ("a", "b"):
        mine = [r for r in log if r[0] == name]
        assert not any(_overlap(x, y) for i, x in enumerate(mine) for y in mine[i + 1:])
    assert any(_overlap(x, y) for x in log if x[0] == "a" for y in log if y[0] == "b")  # engines side by side


def test_dem_jobs_run_every_engines_runs_at_once_and_keep_their_order(record):
    _, log = record
    ended = {}
    engines = [Fake("a"), Fake("b")]
    t = time.perf_counter()
    futures = _start(engines, 6, ended)
    res = {n: f.result(timeout=30) for n, f in futures.items()}
    wall = time.perf_counter() - t
    assert max(r[2] for r in log) < min(r[3] for r in log)  # all six ran at the same time
    assert wall < 3 * SLEEP  # not the 3 x 0.4 s of one chain
    for name in ("a", "b"):  # results in the engine's order: reference, then its variants
        assert [r[0] for r in res[name]] == [name.upper(), f"{name.upper()}, other damping",
                                             f"{name.upper()}, half the rate"]
        assert res[name][2][2].endswith(f"{res[name][0][1].rate / 2:g}")
        assert ended[name] >= max(r[3] for r in log if r[0] == name)


def test_dem_jobs_start_the_references_first_then_the_slowest_variants(record):
    _, log = record
    engines = [Fake("a"), Fake("b")]
    futures = _start(engines, 3)
    for f in futures.values():
        f.result(timeout=30)
    first = sorted(log, key=lambda r: r[2])[:3]
    rate = dem_reference.Protocol().rate
    assert {(r[0], r[1]) for r in first[:2]} == {("a", rate), ("b", rate)}
    assert first[2][1] == rate / 2  # then a half-rate variant: the longest run


def test_one_dem_job_runs_one_dem_process_at_a_time_over_both_engines(record):
    _, log = record
    futures = _start([Fake("a"), Fake("b")], 1)
    for f in futures.values():
        f.result(timeout=30)
    assert len(log) == 6 and not any(_overlap(x, y) for i, x in enumerate(log) for y in log[i + 1:])


def test_as_many_dem_jobs_as_engines_use_the_slot_of_an_engine_whose_runs_are_cached(record):
    # found resuming Fig. 4's scene with LIGGGHTS cached: --dem-jobs 2 with both engines ran YADE's
    # three runs one after another, one core idle
    run, log = record
    run.cached = ("b",)
    futures = _start([Fake("a"), Fake("b")], 2)
    for f in futures.values():
        f.result(timeout=30)
    a = [r for r in log if r[0] == "a"]
    assert len(a) == 3 and any(_overlap(x, y) for i, x in enumerate(a) for y in a[i + 1:])


def test_a_failed_run_cancels_the_runs_not_started_and_fails_its_engine(record):
    run, log = record
    run.fail = "a"
    engines = [Fake("a"), Fake("b")]
    futures = _start(engines, 3)  # six runs on three: the second half is still queued at the failure
    with pytest.raises(dem_reference.DEMError, match="a failed on purpose"):
        futures["a"].result(timeout=30)
    with pytest.raises((RunStopped, dem_reference.DEMError)):
        futures["b"].result(timeout=30)
    assert len(log) < 6  # what had not started did not start


def test_dem_jobs_must_be_a_whole_number():
    with pytest.raises(SceneError, match="--dem-jobs must be a whole number >= 1, got 0"):
        _start([Fake("a")], 0)


def test_the_command_refuses_dem_jobs_below_one_with_a_clear_error():
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "comparisons", "run", "--dem-jobs", "0", "--dry-run", "--out", "x"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "--dem-jobs must be a whole number >= 1, got 0" in p.stderr
    assert "Traceback" not in p.stderr


def test_runs_queued_when_the_runs_are_asked_to_stop_do_not_start(record):
    """Ctrl-C or SIGTERM (``stop_running``) while the first runs go: those queued behind them end
    as stopped without starting, instead of taking the slot a stopped run leaves."""
    from dem_reference.process import stop_running

    run, log = record
    futures = _start([Fake("a"), Fake("b")], 3)  # six runs on three
    time.sleep(SLEEP / 4)
    stop_running("the test stops the runs")
    for f in futures.values():
        with pytest.raises(RunStopped, match="asked to stop"):
            f.result(timeout=30)
    time.sleep(2 * SLEEP)
    assert len(log) == 3  # the three that were running; none of the queued three started
