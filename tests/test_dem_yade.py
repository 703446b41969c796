"""dem_reference against the real YADE engine (never mocked), on small scenes."""
from __future__ import annotations

import shutil

import numpy as np
import pytest
from engine_helpers import run_stock_yade
from netwatch import watch_listeners

import dem_reference
from dem_reference import DEMError, Protocol, load
from dem_reference import engine as E
from dem_reference.limits import RunLimits
from dem_reference.process import execute
from dem_reference.yade import ENGINE as YADE
from linmodel import Scene, simulate

pytestmark = [
    pytest.mark.dem,
    pytest.mark.skipif(not YADE.available(), reason="YADE not installed (/usr/bin/yade, Debian "
                       "package 'yade'; .ci/run installs it with apt-get install -y yade)"),
]

SETTLE_ONLY = dict(theta_end=0.0, snapshots=())


def run(scene, protocol, cache, **kw):
    return dem_reference.run("yade", scene, protocol, cache_dir=cache, **kw)


def model_onset(scene):
    """The model's exact onset (closed form)."""
    return simulate(scene, theta_end=0.0).onset_theta_exact


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("dem_cache")


def model_N_order(run_, theta=0.0):
    c = run_.contacts(theta)
    lat_n = run_.scene.L * (run_.scene.L - 1)
    return -c["Fn"].to_numpy()[:lat_n]  # the model's N: negative in compression


def test_model_start_settles_to_the_same_state(cache):
    """Starting from the model's displacements (used at large L) changes nothing measurable."""
    a = load(run(Scene(L=10), Protocol(**SETTLE_ONLY), cache, progress=False))
    b = load(run(Scene(L=10), Protocol(settle_start="model", **SETTLE_ONLY), cache, progress=False))
    Na, Nb = model_N_order(a), model_N_order(b)
    assert np.max(np.abs(Na - Nb) / np.abs(Na)) < 2e-3
    assert b.meta["settle_iterations"] < a.meta["settle_iterations"]


def test_diagonal_contacts_optional(cache):
    """include_diagonal keeps the (i+1,j)-(i,j+1) pairs, which touch at alpha0 = 60."""
    r = load(run(Scene(L=6), Protocol(include_diagonal=True, **SETTLE_ONLY), cache, progress=False))
    c = r.contacts(0)
    assert (c["dir"] == "diag").sum() > 0 and c["present"].iloc[:30].all()


def test_stock_yade_runs_generated_script(tmp_path, cache):
    """The script stands alone: stock `yade -n -x` gives the same settled state as our runner."""
    scene, prot = Scene(L=6), Protocol(theta_end=0.5, snapshots=(0.5,))
    script = YADE.write_inputs(scene, prot, YADE.Options(), tmp_path)
    text = script.read_text()
    assert "UNITS" in text and f"kn = {prot.units.kn:g}" in text and "m g / kn" in text
    # positive control of the port watcher: the stock launcher does listen (see yade.md)
    with watch_listeners(str(tmp_path)) as (seen, listeners):
        run_stock_yade(script, tmp_path / "out", time_limit=300)
    assert seen, "stock yade was never observed: the port watcher saw no process"
    assert listeners, "stock yade was not seen listening: the no-port check would be blind"
    E.finish(YADE, tmp_path / "out", scene, prot, YADE.Options(), {})
    stock = load(tmp_path / "out")
    ours = load(run(scene, prot, cache, progress=False))
    assert np.allclose(stock.contacts(0.5)["Fn"], ours.contacts(0.5)["Fn"], rtol=1e-9, atol=1e-9)


def test_broken_script_fails_loudly(tmp_path):
    (tmp_path / "scene.py").write_text("from yade import O\nprint('about to fail')\nO.bodies[12345].state.pos\n")
    with pytest.raises(DEMError) as e:
        execute(YADE.command(tmp_path, YADE.Options()), tmp_path, label="yade", limits=RunLimits(time_limit=120),
                progress=False)
    msg = str(e.value)
    assert "exit code 1" in msg and "about to fail" in msg and "IndexError" in msg


def test_two_rates(cache):
    """rate_elastic applies while every contact is below elastic_ratio of its limit, then rate."""
    prot = Protocol(theta_end=3.0, snapshots=(), rate_elastic=4 * Protocol().rate, elastic_ratio=0.8)
    r = load(run(Scene(L=8), prot, cache, progress=False))
    h = r.history()
    # a row's rate is the last one used before it, chosen from the state at the start of its
    # chunk; the ratio grows monotonically before the onset
    prev = h["max_ratio"].shift(1)
    fast = np.isclose(h["rate"], prot.rate_elastic, rtol=1e-8)
    slow = np.isclose(h["rate"], prot.rate, rtol=1e-8)
    assert fast[1] and slow[-1] and (fast | slow)[1:].all()
    assert (prev[fast] < 0.8).all() and (h["max_ratio"][slow] >= 0.8).all()
    exact = model_onset(Scene(L=8, kw=r.kw))
    assert abs(r.onset() - exact) / exact < 0.01


def test_damping_switches_when_the_first_contact_nears_its_limit(cache):
    """damping_elastic until the largest Coulomb ratio reaches elastic_ratio, damping from then on:
    the script's switch (its own reading of the state, once per history row) falls on the first
    row whose ratio, as the project reads the raw frames, is at elastic_ratio or above."""
    prot = Protocol(theta_end=3.0, snapshots=())
    r = load(run(Scene(L=8), prot, cache, progress=False))
    h = r.history()
    first = h["theta"][h["max_ratio"] >= prot.elastic_ratio].iloc[0]
    assert 0 < first < r.onset()
    assert r.meta["theta_sliding_damping"] == pytest.approx(first, abs=1e-9)


def test_yade_batch_table_drives_the_script(tmp_path):
    """A yade-batch parameter table (YADE_BATCH=TABLE:LINE, columns named as the script's
    parameters) overrides the script's own numbers, as yade-batch users expect."""
    import json
    import os
    import subprocess

    script = YADE.write_inputs(Scene(L=6), Protocol(theta_end=1.0, snapshots=(1.0,)), YADE.Options(), tmp_path / "s")
    (tmp_path / "table.txt").write_text("mu theta_end\n0.3 0.5\n0.7 0.25\n")
    for line, (mu, theta_end) in ((2, (0.3, 0.5)), (3, (0.7, 0.25))):
        out = tmp_path / f"o{line}"
        p = subprocess.run(YADE.command(tmp_path / "s", YADE.Options())[:2] + [str(script), f"out={out}"],
                           env=dict(os.environ, YADE_BATCH=f"{tmp_path / 'table.txt'}:{line}", OMP_NUM_THREADS="1"),
                           capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stdout + p.stderr
        meta = json.loads((out / "engine.json").read_text())
        assert meta["params"]["mu"] == mu and meta["params"]["theta_end"] == theta_end
        assert abs(meta["theta_tracked"] - theta_end) < 1e-9


def test_runs_that_differ_in_how_the_wall_turns_or_in_mu_share_one_settling_and_give_the_bits_of_their_own(
        tmp_path, monkeypatch):
    """A comparison's YADE run and its variants that turn the wall otherwise (half the rate, the
    other elastic-phase damping), and the same scene at another friction (a sweep over mu), load
    one settled state, made once, and each result is bit for bit the run that settled by itself
    (resume_helpers.assert_same_result: every snapshot array and the history). The round-off
    variant starts its disks elsewhere, so it settles on its own (its inputs:
    tests/test_protocol.py)."""
    from resume_helpers import assert_same_result

    scene, base = Scene(L=10), Protocol(theta_end=3.0, snapshots=(1.0, 3.0))
    requests = [(scene, base, YADE.Options())] + [(scene, p, o) for _, p, o in
                                                   YADE.uncertainty_variants(base, YADE.Options())
                                                   if p.start_jitter == 0.0]
    requests.append((Scene(L=10, mu=0.2), base, YADE.Options()))  # its onset (near 1) is inside theta 3
    assert len(requests) == 4
    shared = [run(s, p, tmp_path / "shared", options=o, progress=False) for s, p, o in requests]
    settled = sorted((tmp_path / "shared").glob("yade-L10-settled-*[0-9a-f]"))
    assert len(settled) == 1, settled
    metas = [load(r).meta for r in shared]
    assert all(m["settle_loaded"] and m["settled_from"] == settled[0].name for m in metas)
    assert metas[-1]["params"]["mu"] == 0.2 and load(shared[-1]).onset() < 0.8 * load(shared[0]).onset()
    monkeypatch.setattr(type(YADE), "share_settling", False)
    own = [run(s, p, tmp_path / "own", options=o, progress=False) for s, p, o in requests]
    assert not list((tmp_path / "own").glob("*settled*"))
    for a, b in zip(shared, own):
        assert not load(b).meta["settle_loaded"]
        assert load(a).meta["settle_iterations"] == load(b).meta["settle_iterations"]
        assert_same_result(b, a)


def test_the_settled_state_is_keyed_by_the_settling_and_not_by_the_turning():
    """The rate, the dampings after the settling, the history and the friction do not change
    where the shared settled state is; the settling's tolerance, its damping and k_t do."""
    from dem_reference.yade.settled import settled_dir

    scene, p, o = Scene(L=10), Protocol(theta_end=3.0, snapshots=(1.0, 3.0)), YADE.Options()
    here = settled_dir(YADE, scene, p, o, "/c")
    assert settled_dir(YADE, scene, p.replace(rate=0.5 * p.rate, theta_end=20.0, history_dtheta=0.002), o,
                       "/c") == here
    assert settled_dir(YADE, scene, p, o.replace(damping_elastic=0.3, damping=0.1), "/c") == here
    assert settled_dir(YADE, scene, p.replace(settle_tol=3e-6), o, "/c") != here
    assert settled_dir(YADE, scene, p, o.replace(settle_damping=0.5), "/c") != here
    assert settled_dir(YADE, scene, p.replace(history_fine=(1.0, 2.0, 10)), o, "/c") == here
    assert settled_dir(YADE, Scene(L=10, mu=0.1), p, o, "/c") == here
    assert settled_dir(YADE, Scene(L=10, kt=0.2), p, o, "/c") != here


def test_runs_started_together_wait_for_one_settling(tmp_path, monkeypatch):
    """Two of a scene's runs started at once (as --dem-jobs does): one settles, the other waits on
    the lock and loads what it made; the settling ran once."""
    import threading

    from dem_reference.yade import settled as S

    calls = []
    real = S.execute

    def counted(cmd, *a, **kw):
        calls.append(cmd)
        return real(cmd, *a, **kw)

    monkeypatch.setattr(S, "execute", counted)
    scene, base = Scene(L=8), Protocol(theta_end=1.0, snapshots=(1.0,))
    (_, half, opts), *_ = YADE.uncertainty_variants(base, YADE.Options())
    out, errors = {}, []

    def go(name, p, o):
        try:
            out[name] = run(scene, p, tmp_path, options=o, progress=False)
        except BaseException as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=go, args=a) for a in (("base", base, YADE.Options()), ("half", half, opts))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert len([c for c in calls if "settle_only=1" in c]) == 1, calls
    froms = {load(p).meta["settled_from"] for p in out.values()}
    assert len(froms) == 1 and None not in froms


def test_a_run_waiting_for_the_settling_stops_when_the_runs_are_stopped(tmp_path):
    """A run that waits on the settling's lock (another run settles) ends its wait when the runs
    are asked to stop (Ctrl-C, a failing engine beside it), instead of waiting for the lock."""
    import fcntl
    import threading
    import time

    from dem_reference.process import Interrupted, stop_running
    from dem_reference.yade import settled as S

    scene, p, o = Scene(L=8), Protocol(theta_end=1.0, snapshots=(1.0,)), YADE.Options()
    sdir = S.settled_dir(YADE, scene, p, o, tmp_path)
    raised = []
    with open(f"{sdir}.lock", "w") as held:  # the run that settles
        fcntl.flock(held, fcntl.LOCK_EX)

        def waiting():
            try:
                S.ensure_settled(YADE, scene, p, o, tmp_path, None, False)
            except Interrupted as e:
                raised.append(e)

        t = threading.Thread(target=waiting)
        t.start()
        time.sleep(1.0)
        assert t.is_alive() and not raised, "it waits while the lock is held"
        stop_running("the test stops the runs")
        t.join(10)
    assert not t.is_alive() and raised and "the test stops the runs" in str(raised[0])


def test_a_damaged_settled_state_is_made_again_and_not_loaded(tmp_path):
    """A settled state whose saved simulation is not the one its settled.json hashed (a disk that
    filled, a copy cut short) is settled again, and the run is bit for bit the undamaged one's."""
    from resume_helpers import assert_same_result

    from dem_reference.yade import settled as S

    scene, p, o = Scene(L=8), Protocol(theta_end=1.0, snapshots=(1.0,)), YADE.Options()
    first = run(scene, p, tmp_path / "a", options=o, progress=False)
    sdir = S.settled_dir(YADE, scene, p, o, tmp_path / "a")
    assert S.settled_seconds(sdir) is not None
    sim = sdir / S.SIM
    data = bytearray(sim.read_bytes())
    data[len(data) // 2] ^= 0xFF
    sim.write_bytes(bytes(data))
    assert S.settled_seconds(sdir) is None
    shutil.rmtree(first)  # the run again, from the damaged cache
    again = run(scene, p, tmp_path / "a", options=o, progress=False)
    assert S.settled_seconds(sdir) is not None and load(again).meta["settle_loaded"]
    ref = run(scene, p, tmp_path / "b", options=o, progress=False)
    assert_same_result(ref, again)
