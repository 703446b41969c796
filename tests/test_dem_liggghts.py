"""dem_reference's LIGGGHTS side against the real engine (never mocked), on small scenes."""
from __future__ import annotations


import numpy as np
import pytest

from dem_reference.netwatch import watch_listeners

from linmodel import Scene, simulate
from linmodel.equilibrium import initial_state
from linmodel.operators import build_operators

from dem_reference import DEMError, Protocol, load
from dem_reference.liggghts_deck import DeckError, LiggghtsOptions, deck_text, write_deck
from dem_reference.liggghts_runner import (cached_result, execute, liggghts_available,
                                           mpirun_available, result_dir, run)
from dem_reference.reader import BODY_COLUMNS, CONTACT_COLUMNS, WALL_COLUMNS

pytestmark = [
    pytest.mark.dem,
    pytest.mark.skipif(not liggghts_available(), reason="LIGGGHTS not installed (`liggghts` not on "
                       "PATH; Debian package 'liggghts': apt-get install -y liggghts)"),
]

SETTLE_ONLY = dict(theta_end=0.0, snapshots=())
TURN = dict(theta_end=3.0, snapshots=(1.0, 3.0))


def model_state(scene):
    ops = build_operators(scene)
    return ops, initial_state(ops)


def model_onset(scene):
    """The model's exact onset (closed form)."""
    return simulate(scene, theta_end=0.0).onset_theta_exact


def model_N_order(r, theta=0.0):
    L = r.scene.L
    return -r.contacts(theta)["Fn"].to_numpy()[: L * (L - 1)]


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("lig_cache")


@pytest.fixture(scope="module")
def run10(cache):
    """L = 10, stiff walls (100 kn), turned to theta = 3 (past the onset), serial."""
    return run(Scene(L=10), Protocol(**TURN), cache, progress=False)


@pytest.mark.parametrize("L,kw", [(10, None), (8, 1.0)])
def test_settled_state_matches_frictionless_model(cache, L, kw):
    """Every contact's N within 1% of the model's exact frictionless equilibrium (model walls
    as stiff as the DEM's); exactly the model's L(L-1) contacts, no diagonal; T = 0 start."""
    r = load(run(Scene(L=L, kw=kw), Protocol(**SETTLE_ONLY), cache, progress=False))
    assert r.meta["engine"] == "liggghts"
    _, st = model_state(Scene(L=L, kw=r.kw))
    c = r.contacts(0)
    assert len(c) == L * (L - 1) and c["present"].all()          # no diagonal rows appended
    N = model_N_order(r)
    rel = np.abs(N - st.N0) / np.abs(st.N0)
    assert rel.max() < 0.01, f"worst contact {rel.argmax()}: DEM {N[rel.argmax()]} model {st.N0[rel.argmax()]}"
    assert np.abs(c["Ft"]).max() < 1e-9
    w = r.wall_contacts(0)
    assert (w["wall"] == "xi").sum() == L and (w["wall"] == "eta").sum() == L
    assert np.abs(w["Ft"]).max() < 1e-9


def test_diagonal_pairs_touch_but_are_excluded():
    """At alpha0 = 60 the (i+1,j)-(i,j+1) pairs touch: the parity types keep them out."""
    sc = Scene(L=6)
    text = deck_text(sc, Protocol(**SETTLE_ONLY))
    assert "neigh_modify    delay 0 exclude type 1 1 exclude type 2 2" in text
    d = np.hypot(*(np.array(sc.xi) - np.array(sc.eta)))
    assert abs(d - 1.0) < 1e-12   # the diagonal pair is exactly at contact distance 2a
    with_diag = deck_text(sc, Protocol(include_diagonal=True, **SETTLE_ONLY))
    assert "exclude" not in with_diag.split("neigh_modify")[1].splitlines()[0]


def test_tables_match_yade_format(run10):
    r = load(run10)
    c, w, b, h = r.contacts(1.0), r.wall_contacts(1.0), r.bodies(1.0), r.history()
    assert list(c.columns) == CONTACT_COLUMNS and list(w.columns) == WALL_COLUMNS
    assert list(b.columns) == BODY_COLUMNS
    assert len(c) == 90 and len(b) == 55 and len(w) == 20
    assert (c["dir"].iloc[:45] == "xi").all() and tuple(c.iloc[45][["i", "j"]]) == (0, 0)
    assert np.abs(b["x"] - (b["i"] + np.cos(r.scene.a0) * b["j"])).max() < 1e-3
    assert np.isclose(h["theta"].iloc[-1], 3.0) and h["theta"].diff().dropna().max() <= 0.02 + 1e-9
    assert abs(r.meta["theta_from_wall_orientation"] - 3.0) < 1e-6   # fitted to the engine's overlaps


def test_global_force_balance(run10):
    r = load(run10)
    for theta in r.thetas:
        w = r.wall_contacts(theta)
        R = (w["Fn"].to_numpy()[:, None] * w[["nx", "ny"]].to_numpy()).sum(axis=0)
        weight = r.scene.n_sites * np.array(r.scene.gravity)
        assert np.linalg.norm(R + weight) < 1e-3 * np.linalg.norm(weight), (theta, R, weight)


def test_onset_matches_model(run10):
    """First contact at the Coulomb limit within 1% of the model's exact onset (same walls);
    sliding contacts sit exactly at the limit."""
    r = load(run10)
    exact = model_onset(Scene(L=10, kw=r.kw))
    assert abs(r.onset() - exact) / exact < 0.01, (r.onset(), exact)
    c = r.contacts(3.0)
    assert c["sliding"].sum() >= 1 and c["ratio"].max() < 1 + 1e-6


def test_cache_reuses_and_invalidates(cache, run10):
    run_id = load(run10).meta["run_id"]
    again = run(Scene(L=10), Protocol(**TURN), cache, progress=False)
    assert again == run10 and load(again).meta["run_id"] == run_id  # the same files, not a rerun
    assert cached_result(Scene(L=10, mu=0.4), Protocol(**TURN), cache) is None
    assert cached_result(Scene(L=10), Protocol(**TURN), cache, options=LiggghtsOptions(zeta=0.2)) is None
    assert result_dir(Scene(L=10), Protocol(**TURN), cache, np_=2) != run10


def test_no_listening_socket_while_running(tmp_path):
    with watch_listeners(str(tmp_path), by="cwd") as (seen, listeners):
        run(Scene(L=10), Protocol(theta_end=2.0, snapshots=()), tmp_path, progress=False)
    assert seen, "the LIGGGHTS process was never observed: the check would be vacuous"
    assert not listeners, f"LIGGGHTS opened listening sockets {listeners}"


def test_broken_deck_fails_with_engine_message(tmp_path):
    write_deck(Scene(L=6), Protocol(**SETTLE_ONLY), tmp_path)
    deck = tmp_path / "in.deck"
    deck.write_text(deck.read_text().replace("pair_style      gran", "pair_style      nonsense_style", 1))
    with pytest.raises(DEMError) as e:
        execute(tmp_path, wall_time_limit=120, progress=False)
    msg = str(e.value)
    assert "exit code 1" in msg and "ERROR" in msg and "pair style" in msg.lower(), msg


def test_unstable_time_step_fails(tmp_path):
    with pytest.raises(DEMError, match=r"(?i)unstable|did not reach|lost atoms") as e:
        run(Scene(L=8), Protocol(dt_safety=4.0, theta_end=1.0, snapshots=()), tmp_path, progress=False)
    assert "time step" in str(e.value) or "Lost atoms" in str(e.value)


def test_wall_time_limit(tmp_path):
    with pytest.raises(DEMError, match="wall-time limit"):
        run(Scene(L=12), Protocol(theta_end=20.0, snapshots=(), wall_time_limit=2.0), tmp_path,
            progress=False)


def test_unsupported_requests_refused():
    with pytest.raises(DeckError, match="sliding"):
        deck_text(Scene(L=6, walls="fixed"))
    with pytest.raises(DeckError, match="multiple of history_dtheta"):
        deck_text(Scene(L=6), Protocol(theta_end=1.0, snapshots=(0.515,)))
    with pytest.raises(DeckError, match="rate_elastic"):
        deck_text(Scene(L=6), Protocol(rate_elastic=1e-7, theta_end=1.0, snapshots=()))


@pytest.mark.skipif(not mpirun_available(), reason="mpirun not installed (apt-get install -y openmpi-bin)")
def test_two_processes_agree_with_serial(cache, run10):
    r1 = load(run10)
    r2 = load(run(Scene(L=10), Protocol(**TURN), cache, np=2, progress=False))
    assert r2.meta["np"] == 2
    # round-off of the summation order under MPI only (measured: 4e-6 m g at theta = 3);
    # the tolerance is 1e-4 m g, far below the 1% model targets
    for theta in r1.thetas:
        c1, c2 = r1.contacts(theta), r2.contacts(theta)
        assert np.abs(c1["Fn"] - c2["Fn"]).max() < 1e-4
        assert np.abs(c1["Ft"] - c2["Ft"]).max() < 1e-4
        assert (c1["sliding"] == c2["sliding"]).all()
    assert abs(r1.onset() - r2.onset()) < 1e-4


@pytest.mark.validate
def test_L30_onset_and_initial_N(cache):
    """Default scene: onset within 1% of the rigid model's, initial N within 1%."""
    r = load(run(Scene(L=30), Protocol(theta_end=4.0, snapshots=(2.0, 4.0)), cache, progress=False))
    exact = model_onset(Scene(L=30))
    assert abs(r.onset() - exact) / exact < 0.01, (r.onset(), exact)
    _, st = model_state(Scene(L=30, kw=r.kw))
    assert (np.abs(model_N_order(r) - st.N0) / np.abs(st.N0)).max() < 0.01


@pytest.mark.validate
def test_eta_wall_rotation_mirrors(cache):
    sc = Scene(L=10).mirrored()
    r = load(run(sc, Protocol(theta_end=3.0, snapshots=()), cache, progress=False))
    exact = model_onset(Scene(L=10, kw=r.kw).mirrored())
    assert abs(r.onset() - exact) / exact < 0.01, (r.onset(), exact)
