"""dem_reference's LIGGGHTS side against the real engine (never mocked), on small scenes."""
from __future__ import annotations

import numpy as np
import pytest
from engine_helpers import deck_text

import dem_reference
from dem_reference import DEMError, Protocol, load
from dem_reference.liggghts import ENGINE as LIGGGHTS
from dem_reference.liggghts import mpirun_available
from dem_reference.liggghts.options import DeckError, LiggghtsOptions
from dem_reference.limits import RunLimits
from dem_reference.process import execute
from linmodel import Scene

pytestmark = [
    pytest.mark.dem,
    pytest.mark.skipif(not LIGGGHTS.available(), reason="LIGGGHTS not installed (`liggghts` not on "
                       "PATH; Debian package 'liggghts': apt-get install -y liggghts)"),
]

SETTLE_ONLY = dict(theta_end=0.0, snapshots=())
TURN = dict(theta_end=3.0, snapshots=(1.0, 3.0))


def run(scene, protocol, cache, np=1, **kw):
    return dem_reference.run("liggghts", scene, protocol, LiggghtsOptions(np=np), cache, **kw)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("lig_cache")


@pytest.fixture(scope="module")
def run10(cache):
    """L = 10, stiff walls (100 kn), turned to theta = 3 (past the onset), serial."""
    return run(Scene(L=10), Protocol(**TURN), cache, progress=False)


def test_diagonal_pairs_touch_but_are_excluded():
    """At alpha0 = 60 the (i+1,j)-(i,j+1) pairs touch: the parity types keep them out."""
    sc = Scene(L=6)
    text = deck_text(sc, Protocol(**SETTLE_ONLY))
    assert "neigh_modify    delay 0 exclude type 1 1 exclude type 2 2" in text
    d = np.hypot(*(np.array(sc.xi) - np.array(sc.eta)))
    assert abs(d - 1.0) < 1e-12   # the diagonal pair is exactly at contact distance 2a
    with_diag = deck_text(sc, Protocol(include_diagonal=True, **SETTLE_ONLY))
    assert "exclude" not in with_diag.split("neigh_modify")[1].splitlines()[0]


def test_broken_deck_fails_with_engine_message(tmp_path):
    opts = LiggghtsOptions()
    deck = LIGGGHTS.write_inputs(Scene(L=6), Protocol(**SETTLE_ONLY), opts, tmp_path)
    deck.write_text(deck.read_text().replace("pair_style      gran", "pair_style      nonsense_style", 1))
    with pytest.raises(DEMError) as e:
        execute(LIGGGHTS.command(tmp_path, opts), tmp_path, label="liggghts", limits=RunLimits(time_limit=120), progress=False,
                env=LIGGGHTS.env(opts), error_prefixes=LIGGGHTS.error_prefixes)
    msg = str(e.value)
    assert "exit code 1" in msg and "ERROR" in msg and "pair style" in msg.lower(), msg


def test_unsupported_requests_refused():
    with pytest.raises(DeckError, match="sliding"):
        deck_text(Scene(L=6, walls="fixed"))
    with pytest.raises(DeckError, match="multiple of history_dtheta"):
        deck_text(Scene(L=6), Protocol(theta_end=1.0, snapshots=(0.515,)))
    with pytest.raises(DeckError, match="rate_elastic"):
        deck_text(Scene(L=6), Protocol(rate_elastic=1e-7, theta_end=1.0, snapshots=()))


@pytest.mark.skipif(not mpirun_available(), reason="mpirun not installed (apt-get install -y openmpi-bin)")
def test_two_processes_agree_with_serial(cache):
    """Without the dither (whose random stream differs by rank), two MPI processes give the
    serial run to the round-off of the summation order."""
    opts = LiggghtsOptions(dither=0.0)
    r1 = load(dem_reference.run("liggghts", Scene(L=10), Protocol(**TURN), opts, cache, progress=False))
    r2 = load(dem_reference.run("liggghts", Scene(L=10), Protocol(**TURN), opts.replace(np=2), cache, progress=False))
    assert r2.meta["np"] == 2
    # round-off of the summation order under MPI only (measured: 4e-6 m g at theta = 3);
    # the tolerance is 1e-4 m g, far below the 1% model targets
    for theta in r1.thetas:
        c1, c2 = r1.contacts(theta), r2.contacts(theta)
        assert np.abs(c1["Fn"] - c2["Fn"]).max() < 1e-4
        assert np.abs(c1["Ft"] - c2["Ft"]).max() < 1e-4
        assert (c1["sliding"] == c2["sliding"]).all()
    assert abs(r1.onset() - r2.onset()) < 1e-4


def test_var_overrides_the_decks_variable_block(tmp_path):
    """The deck's parameters are index variables: ``liggghts -var NAME VALUE`` overrides them."""
    import subprocess

    from dem_reference.liggghts import SERIAL_ENV

    opts = LiggghtsOptions()
    LIGGGHTS.write_inputs(Scene(L=6), Protocol(**SETTLE_ONLY), opts, tmp_path)
    text = (tmp_path / "in.deck").read_text()
    assert "variable        dt " in text and " index " in text.split("variable        dt ")[1].splitlines()[0]
    for extra, expect in (([], None), (["-var", "dt", "2.5e-06"], "dt=2.5e-06")):
        p = subprocess.run(LIGGGHTS.command(tmp_path, opts) + extra, cwd=tmp_path, capture_output=True, text=True,
                           timeout=300, env={**__import__("os").environ, **SERIAL_ENV})
        assert p.returncode == 0, p.stdout[-2000:]
        scene_line = next(ln for ln in p.stdout.splitlines() if ln.startswith("DEM_SCENE"))
        assert (expect in scene_line) if expect else ("dt=2.5e-06" not in scene_line), scene_line


@pytest.mark.skipif(not mpirun_available(), reason="mpirun not installed (apt-get install -y openmpi-bin)")
def test_mpi_run_listens_on_loopback_only(tmp_path):
    """Under mpirun (np = 2) Open MPI's runtime must listen (its out-of-band TCP), and binds
    INADDR_ANY whatever its MCA parameters say: every socket it opens must be unreachable from
    outside, bound to loopback or in a private network namespace that has only ``lo``."""
    from netwatch import net_namespace, watch_listeners

    with watch_listeners(str(tmp_path), by="cwd") as (seen, listeners):
        run(Scene(L=6), Protocol(theta_end=1.0, snapshots=()), tmp_path, np=2, progress=False)
    assert seen, "mpirun was never observed: the check would be vacuous"
    assert listeners, "mpirun was not seen listening: the watcher may be blind (positive control)"
    reachable = [str(x) for x in listeners if x.reachable]
    assert not reachable, f"reachable listening sockets: {reachable}"
    assert all(not x.host_namespace and x.namespace != net_namespace() for x in listeners), \
        [str(x) for x in listeners]
