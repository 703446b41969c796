"""dem_reference against the real YADE engine (never mocked), on small scenes."""
from __future__ import annotations

import numpy as np
import pytest

from dem_reference.netwatch import watch_listeners

from linmodel import Scene, simulate
from linmodel.equilibrium import initial_state
from linmodel.operators import build_operators

from dem_reference import DEMError, Protocol, load, run, run_stock_yade, yade_available, write_script
from dem_reference.reader import CONTACT_COLUMNS, BODY_COLUMNS, WALL_COLUMNS
from dem_reference.runner import cached_result, execute, result_dir

pytestmark = [
    pytest.mark.dem,
    pytest.mark.skipif(not yade_available(), reason="YADE not installed (/usr/bin/yade, Debian "
                       "package 'yade'; .ci/run installs it with apt-get install -y yade)"),
]

SETTLE_ONLY = dict(theta_end=0.0, snapshots=())


def model_state(scene):
    ops = build_operators(scene)
    return ops, initial_state(ops)


def model_onset(scene):
    """The model's exact onset (closed form)."""
    return simulate(scene, theta_end=0.0).onset_theta_exact


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("dem_cache")


@pytest.fixture(scope="module")
def run10(cache):
    """L = 10, stiff walls (100 kn), turned to theta = 3 (past the onset)."""
    return run(Scene(L=10), Protocol(theta_end=3.0, snapshots=(1.0, 3.0)), cache, progress=False)


def model_N_order(run_, theta=0.0):
    c = run_.contacts(theta)
    lat_n = run_.scene.L * (run_.scene.L - 1)
    return -c["Fn"].to_numpy()[:lat_n]  # the model's N: negative in compression


@pytest.mark.parametrize("L,kw", [(10, None), (8, 1.0)])
def test_settled_state_matches_frictionless_model(cache, L, kw):
    """Every contact's N within 1% of the model's exact frictionless equilibrium, with the
    model's walls as stiff as the DEM's (rigid scene: DEM walls 100 kn vs model kw = 100)."""
    scene = Scene(L=L, kw=kw)
    r = load(run(scene, Protocol(**SETTLE_ONLY), cache, progress=False))
    model = Scene(L=L, kw=r.kw)
    _, st = model_state(model)
    N = model_N_order(r)
    assert r.contacts(0)["present"].iloc[: L * (L - 1)].all()
    rel = np.abs(N - st.N0) / np.abs(st.N0)
    assert rel.max() < 0.01, f"worst contact {rel.argmax()}: DEM {N[rel.argmax()]} model {st.N0[rel.argmax()]}"
    # and it is the model's T = 0 start
    assert np.abs(r.contacts(0)["Ft"]).max() < 1e-9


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


def test_rigid_model_close_to_stiff_walls(run10):
    r = load(run10)
    _, st = model_state(Scene(L=10))
    rel = np.linalg.norm(model_N_order(r) - st.N0) / np.linalg.norm(st.N0)
    assert rel < 0.01


def test_global_force_balance(run10):
    """Weight of the packing against the wall reactions (frictionless walls: normal only)."""
    r = load(run10)
    for theta in r.thetas:
        w = r.wall_contacts(theta)
        R = (w["Fn"].to_numpy()[:, None] * w[["nx", "ny"]].to_numpy()).sum(axis=0)
        weight = r.scene.n_sites * np.array(r.scene.gravity)
        # settled: static to the settling tolerance; turning: the stiff wall springs ring
        # (the wall row's inertia takes up a few 1e-3 of the weight), see yade.md
        tol = 1e-4 if theta == 0 else 1e-2
        assert np.linalg.norm(R + weight) < tol * np.linalg.norm(weight), (theta, R, weight)
        assert np.abs(w["Ft"]).max() < 1e-9  # frictionless walls


def test_tables_and_units(run10):
    r = load(run10)
    c, w, b, h = r.contacts(1.0), r.wall_contacts(1.0), r.bodies(1.0), r.history()
    assert list(c.columns) == CONTACT_COLUMNS and list(w.columns) == WALL_COLUMNS
    assert list(b.columns) == BODY_COLUMNS
    assert len(c) == 90 and len(b) == 55 and len(w) == 20
    assert set(c["dir"]) == {"xi", "eta"} and set(w["wall"]) == {"xi", "eta"}
    assert c.attrs["scene"] == Scene(L=10) and c.attrs["units"] == r.units
    # lattice order = linmodel's: xi contacts first, each by its lower site
    assert (c["dir"].iloc[:45] == "xi").all() and tuple(c.iloc[45][["i", "j"]]) == (0, 0)
    # positions in 2a near the lattice sites; displacements of order m g / kn units
    x_ref = b["i"] + np.cos(r.scene.a0) * b["j"]
    assert np.abs(b["x"] - x_ref).max() < 1e-3
    assert np.isclose(h["theta"].iloc[-1], 3.0) and h["theta"].diff().dropna().max() <= 0.02 + 1e-9
    # the wall has turned by exactly theta (tracked and from the wall body's orientation)
    assert abs(r.meta["theta_from_wall_orientation"] - 3.0) < 1e-6


def test_onset_matches_model(run10):
    """First contact at the Coulomb limit within 1% of the model's exact onset (same walls)."""
    r = load(run10)
    exact = model_onset(Scene(L=10, kw=r.kw))
    assert abs(r.onset() - exact) / exact < 0.01, (r.onset(), exact)
    # and the torque from the wall row starts at the model's value
    from linmodel.equilibrium import wall_reactions, wall_torque
    ops, st = model_state(Scene(L=10, kw=r.kw))
    Rx, Re = wall_reactions(ops, st.N0, st.T0, st.q0, 0.0)
    tau = wall_torque(ops, Rx, Re)
    assert abs(r.history()["torque_row"].iloc[0] - tau) / abs(tau) < 0.01


def test_cache_reuses_and_invalidates(cache, run10):
    scene, prot = Scene(L=10), Protocol(theta_end=3.0, snapshots=(1.0, 3.0))
    run_id = load(run10).meta["run_id"]
    again = run(scene, prot, cache, progress=False)
    assert again == run10
    assert load(again).meta["run_id"] == run_id  # the same files, not a rerun
    assert cached_result(scene, prot, cache) == run10
    for other in (Scene(L=10, mu=0.4), Scene(L=10, kw=100.0)):
        assert cached_result(other, prot, cache) is None
    changed = prot.replace(history_dtheta=0.01)
    assert cached_result(scene, changed, cache) is None
    assert result_dir(scene, changed, cache) != run10


def test_no_listening_socket_while_running(tmp_path):
    with watch_listeners(str(tmp_path)) as (seen, listeners):
        run(Scene(L=10), Protocol(theta_end=2.0, snapshots=()), tmp_path, progress=False)
    assert seen, "the YADE process was never observed: the check would be vacuous"
    assert not listeners, f"YADE opened listening sockets {listeners}"


def test_stock_yade_runs_generated_script(tmp_path, cache):
    """The script stands alone: stock `yade -n -x` gives the same settled state as our runner."""
    scene, prot = Scene(L=6), Protocol(theta_end=0.5, snapshots=(0.5,))
    script = write_script(scene, prot, tmp_path / "scene.py")
    text = script.read_text()
    assert "UNITS" in text and f"kn = {prot.units.kn:g}" in text and "m g / kn" in text
    # positive control of the port watcher: the stock launcher does listen (see yade.md)
    with watch_listeners(str(tmp_path)) as (seen, listeners):
        run_stock_yade(script, tmp_path / "out", wall_time_limit=300)
    assert seen, "stock yade was never observed: the port watcher saw no process"
    assert listeners, "stock yade was not seen listening: the no-port check would be blind"
    stock = load(tmp_path / "out")
    ours = load(run(scene, prot, cache, progress=False))
    assert np.allclose(stock.contacts(0.5)["Fn"], ours.contacts(0.5)["Fn"], rtol=1e-9, atol=1e-9)


def test_broken_script_fails_loudly(tmp_path):
    script = tmp_path / "broken.py"
    script.write_text("from yade import O\nprint('about to fail')\nO.bodies[12345].state.pos\n")
    with pytest.raises(DEMError) as e:
        execute(script, tmp_path, wall_time_limit=120, progress=False)
    msg = str(e.value)
    assert "exit code 1" in msg and "about to fail" in msg and "IndexError" in msg


def test_unstable_time_step_fails(tmp_path):
    with pytest.raises(DEMError, match=r"(?i)unstable|did not reach") as e:
        run(Scene(L=8), Protocol(dt_safety=4.0, theta_end=1.0, snapshots=()), tmp_path, progress=False)
    assert "time step" in str(e.value)


def test_wall_time_limit(tmp_path):
    with pytest.raises(DEMError, match="wall-time limit"):
        run(Scene(L=12), Protocol(theta_end=20.0, snapshots=(), wall_time_limit=3.0), tmp_path,
            progress=False)


def test_two_rates(cache):
    """rate_elastic applies while every contact is below elastic_ratio of its limit, then rate."""
    prot = Protocol(theta_end=3.0, snapshots=(), rate_elastic=4 * Protocol().rate, elastic_ratio=0.8)
    r = load(run(Scene(L=8), prot, cache, progress=False))
    h = r.history()
    prev = h["max_ratio"].shift(1)  # each step's rate is chosen from the state before it
    fast = np.isclose(h["rate"], prot.rate_elastic, rtol=1e-8)
    slow = np.isclose(h["rate"], prot.rate, rtol=1e-8)
    assert fast[1] and slow[-1] and (fast | slow)[1:].all()
    assert (prev[fast] < 0.8).all() and (prev[slow] >= 0.8).all()
    exact = model_onset(Scene(L=8, kw=r.kw))
    assert abs(r.onset() - exact) / exact < 0.01


def test_fixed_walls_refused():
    from dem_reference.yade_script import ScriptError, script_text
    with pytest.raises(ScriptError, match="sliding"):
        script_text(Scene(L=6, walls="fixed"))


@pytest.mark.validate
def test_L30_onset_and_initial_N(cache):
    """Default scene: onset within 1% of the rigid model's, initial N within 1% (relative L2)."""
    prot = Protocol(theta_end=4.0, snapshots=(2.0, 4.0))
    r = load(run(Scene(L=30), prot, cache, progress=False))
    exact = model_onset(Scene(L=30))
    assert abs(r.onset() - exact) / exact < 0.01, (r.onset(), exact)
    _, st = model_state(Scene(L=30, kw=r.kw))
    N = model_N_order(r)
    assert (np.abs(N - st.N0) / np.abs(st.N0)).max() < 0.01


@pytest.mark.validate
def test_eta_wall_rotation_mirrors(cache):
    """Turning the eta-wall of the mirrored scene gives the mirrored onset."""
    sc = Scene(L=10).mirrored()
    r = load(run(sc, Protocol(theta_end=3.0, snapshots=()), cache, progress=False))
    exact = model_onset(Scene(L=10, kw=r.kw).mirrored())
    assert abs(r.onset() - exact) / exact < 0.01, (r.onset(), exact)
