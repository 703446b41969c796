"""Every registered DEM engine (dem_reference.ENGINES) against its real binary, never mocked, on
small scenes: the same scene, the same shared result, the same checks. Engine-specific
behaviour is in test_dem_yade.py and test_dem_liggghts.py."""
from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from netwatch import watch_listeners
from resume_helpers import cli, kill_and_resume, terminate_gracefully

import dem_reference
from dem_reference import DEMError, Protocol, RequestError, RunLimits, RunStopped, load
from dem_reference import engine as E
from dem_reference.fileformat import ResultError
from dem_reference.reader import BODY_COLUMNS, CONTACT_COLUMNS, WALL_COLUMNS
from linmodel import Scene, simulate
from linmodel.equilibrium import initial_state, wall_reactions, wall_torque
from linmodel.operators import build_operators

pytestmark = pytest.mark.dem

SETTLE_ONLY = dict(theta_end=0.0, snapshots=())
TURN = dict(theta_end=3.0, snapshots=(1.0, 3.0))
# Force balance of the weight against the wall reactions, as a fraction of the weight. YADE's
# stiff wall springs ring while the wall turns (the wall row's inertia takes a few 1e-3 of it).
BALANCE_TOL = {"yade": (1e-4, 1e-2), "liggghts": (1e-3, 1e-3)}


@pytest.fixture(scope="module", params=sorted(dem_reference.ENGINES))
def engine(request):
    eng = dem_reference.ENGINES[request.param]
    if not eng.available():
        pytest.skip(eng.missing())
    return eng


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("dem_cache")


def run(engine, scene, protocol, cache, **kw):
    return dem_reference.run(engine, scene, protocol, cache_dir=cache, progress=False, **kw)


@pytest.fixture(scope="module")
def run10(engine, cache):
    """L = 10, walls 100 kn, turned to theta = 3 (past the onset)."""
    return run(engine, Scene(L=10), Protocol(**TURN), cache)


def model_state(scene):
    ops = build_operators(scene)
    return ops, initial_state(ops)


def model_N(r, theta=0.0):
    L = r.scene.L
    return -r.contacts(theta)["Fn"].to_numpy()[: L * (L - 1)]  # the model's N: negative in compression


@pytest.mark.parametrize("L,kw", [(10, None), (8, 1.0)])
def test_settled_state_matches_frictionless_model(engine, cache, L, kw):
    """Every contact's N within 1% of the model's exact frictionless equilibrium (model walls as
    stiff as the DEM's); exactly the model's L(L-1) contacts, each wall L of them; T = 0 start."""
    r = load(run(engine, Scene(L=L, kw=kw), Protocol(**SETTLE_ONLY), cache))
    assert r.meta["engine"] == engine.name
    _, st = model_state(Scene(L=L, kw=r.kw))
    c = r.contacts(0)
    assert len(c) == L * (L - 1) and c["present"].all()
    rel = np.abs(model_N(r) - st.N0) / np.abs(st.N0)
    assert rel.max() < 0.01, f"worst contact {rel.argmax()}: DEM {model_N(r)[rel.argmax()]} model {st.N0[rel.argmax()]}"
    assert np.abs(c["Ft"]).max() < 1e-9
    w = r.wall_contacts(0)
    assert (w["wall"] == "xi").sum() == L and (w["wall"] == "eta").sum() == L and np.abs(w["Ft"]).max() < 1e-9


def test_rigid_model_close_to_stiff_walls(run10):
    r = load(run10)
    _, st = model_state(Scene(L=10))
    assert np.linalg.norm(model_N(r) - st.N0) / np.linalg.norm(st.N0) < 0.01


def test_global_force_balance(engine, run10):
    """Weight of the packing against the wall reactions (frictionless walls: normal only)."""
    r = load(run10)
    settled, turning = BALANCE_TOL[engine.name]
    for theta in r.thetas:
        w = r.wall_contacts(theta)
        R = (w["Fn"].to_numpy()[:, None] * w[["nx", "ny"]].to_numpy()).sum(axis=0)
        weight = r.scene.n_sites * np.array(r.scene.gravity)
        tol = settled if theta == 0 else turning
        assert np.linalg.norm(R + weight) < tol * np.linalg.norm(weight), (theta, R, weight)
        assert np.abs(w["Ft"]).max() < 1e-9


def test_tables_and_units(run10):
    r = load(run10)
    c, w, b, h = r.contacts(1.0), r.wall_contacts(1.0), r.bodies(1.0), r.history()
    assert list(c.columns) == CONTACT_COLUMNS and list(w.columns) == WALL_COLUMNS
    assert list(b.columns) == BODY_COLUMNS
    assert len(c) == 90 and len(b) == 55 and len(w) == 20
    assert set(c["dir"]) == {"xi", "eta"} and set(w["wall"]) == {"xi", "eta"}
    assert c.attrs["scene"] == Scene(L=10) and c.attrs["units"] == r.units
    assert (c["dir"].iloc[:45] == "xi").all() and tuple(c.iloc[45][["i", "j"]]) == (0, 0)  # linmodel's order
    assert np.abs(b["x"] - (b["i"] + np.cos(r.scene.a0) * b["j"])).max() < 1e-3  # positions in 2a
    assert np.isclose(h["theta"].iloc[-1], 3.0) and h["theta"].diff().dropna().max() <= 0.02 + 1e-9
    # the wall has turned by exactly theta: the engine's own wall orientation or overlaps say so
    assert abs(r.meta["theta_from_wall_orientation"] - 3.0) < 1e-6


def test_onset_and_initial_torque_match_model(run10):
    """First contact at the Coulomb limit within 1% of the model's exact onset (same walls), and
    the torque rebuilt from the wall row at the model's value; past the onset contacts slide at
    the limit and none goes beyond it. At L = 10 one to three contacts carry the sliding, and a
    row may catch them just off it (a slip event unloads them: LIGGGHTS has one at the limit on
    76% of the rows past the onset, YADE on more), so the sliding is asserted over the rows past
    the onset, the cone at the snapshot."""
    r = load(run10)
    exact = simulate(Scene(L=10, kw=r.kw), theta_end=0.0).onset_theta_exact
    assert abs(r.onset() - exact) / exact < 0.01, (r.onset(), exact)
    ops, st = model_state(Scene(L=10, kw=r.kw))
    tau = wall_torque(ops, *wall_reactions(ops, st.N0, st.T0, st.q0, 0.0))
    assert abs(r.history()["torque_row"].iloc[0] - tau) / abs(tau) < 0.01
    h = r.history()
    past = h[h["theta"] > r.onset() + 0.1]
    # most rows have a contact at the limit, and every row one near it (within 1e-3)
    assert (past["n_sliding"] >= 1).mean() >= 0.5 and past["max_ratio"].min() > 0.999, past["n_sliding"].tolist()
    c = r.contacts(3.0)
    assert c["ratio"].max() < 1 + 1e-6 and c["ratio"].max() > 0.999
    assert c["sliding"].sum() == h["n_sliding"].iloc[-1]


def test_cache_reuses_and_invalidates(engine, cache, run10):
    scene, prot = Scene(L=10), Protocol(**TURN)
    run_id = load(run10).meta["run_id"]
    again = run(engine, scene, prot, cache)
    assert again == run10 and load(again).meta["run_id"] == run_id  # the same files, not a rerun
    assert E.cached_result(engine, scene, prot, None, cache) == run10
    for other in (Scene(L=10, mu=0.4), Scene(L=10, kw=100.0)):
        assert E.cached_result(engine, other, prot, None, cache) is None
    changed = prot.replace(history_dtheta=0.01)
    assert E.cached_result(engine, scene, changed, None, cache) is None
    assert E.result_dir(engine, scene, changed, None, cache) != run10


@pytest.mark.parametrize("damage", ["truncate history", "truncate snapshot", "truncate meta", "empty snapshot",
                                    "delete manifest"])
def test_damaged_cache_entry_is_rebuilt(engine, tmp_path, damage):
    """A cached result whose files do not match its manifest is never reused: the next request
    reruns the engine (and says so), and load() refuses the damaged directory with one line."""
    scene, prot = Scene(L=6), Protocol(theta_end=1.0, snapshots=(1.0,))
    path = run(engine, scene, prot, tmp_path)
    first = load(path).meta["run_id"]
    snap = path / load(path).meta["snapshots"][-1]["file"]
    if damage == "truncate history":
        (path / "history.csv").write_text((path / "history.csv").read_text()[:40])
    elif damage == "truncate snapshot":
        snap.write_bytes(snap.read_bytes()[:100])
    elif damage == "truncate meta":
        (path / "meta.json").write_text((path / "meta.json").read_text()[:30])
    elif damage == "empty snapshot":
        snap.write_bytes(b"")
    else:
        (path / "manifest.json").unlink()
    with pytest.raises(ResultError):
        load(path)
    assert E.cached_result(engine, scene, prot, None, tmp_path) is None
    again = run(engine, scene, prot, tmp_path)
    assert again == path and load(again).meta["run_id"] != first


def test_no_listening_socket_while_running(engine, tmp_path):
    with watch_listeners(str(tmp_path), by="cwd") as (seen, listeners):
        run(engine, Scene(L=10), Protocol(theta_end=2.0, snapshots=()), tmp_path)
    assert seen, f"the {engine.title} process was never observed: the check would be vacuous"
    assert not listeners, f"{engine.title} opened listening sockets {listeners}"


def test_unstable_time_step_fails_with_the_reason(engine, tmp_path):
    with pytest.raises(DEMError, match=r"(?i)unstable|did not reach|lost atoms") as e:
        run(engine, Scene(L=8), Protocol(dt_safety=4.0, theta_end=1.0, snapshots=()), tmp_path)
    assert "time step" in str(e.value) or "Lost atoms" in str(e.value)


def test_a_time_limit_stops_the_engine_and_keeps_its_work_folder(engine, tmp_path):
    """--time-limit stops the engine (asked to checkpoint first); nothing is published, the work
    folder stays, and the message says where and how to resume, with the engine's last output."""
    with pytest.raises(RunStopped, match="time limit of 2 s") as e:
        run(engine, Scene(L=12), Protocol(theta_end=20.0, snapshots=()), tmp_path, limits=RunLimits(time_limit=2.0))
    assert e.value.work.is_dir() and ".running-" in e.value.work.name
    # YADE's shared settled state (dem_reference.yade.settled) may be made before the limit: no result
    assert not [p for p in tmp_path.iterdir() if ".running-" not in p.name and "-settled-" not in p.name], \
        "nothing was published"
    first, _, tail = str(e.value).partition("\n--- last output ---\n")
    assert str(e.value.work) in first and ("rerun the same command" in first or "starts afresh" in first)
    assert tail.strip(), "the engine's last output belongs in the message"


def test_a_killed_run_resumes_to_the_uninterrupted_result(engine, run10, tmp_path):
    """The run10 request from the command line, killed (command and engine) at a random moment
    after its first checkpoint; the same command resumes it, and the result equals run10 bit for
    bit (resume_helpers.py)."""
    assert [str(t) for t in Protocol(**TURN).snapshots] == ["1.0", "3.0"] and TURN["theta_end"] == 3.0
    kill_and_resume(engine, tmp_path / "resumed", run10)


def test_sigterm_to_the_command_checkpoints_and_stops_its_engine(engine, tmp_path):
    terminate_gracefully(engine, tmp_path / "stopped")


def test_a_changed_time_limit_reuses_the_cached_result(engine, cache, run10):
    """Limits and the checkpoint interval are not part of the cache key: the same request with
    other limits is the cached result, not a rerun."""
    limits = RunLimits(time_limit=12345.0, stall_minutes=1.5, checkpoint_minutes=0.25)
    again = run(engine, Scene(L=10), Protocol(**TURN), cache, limits=limits)
    assert again == run10 and load(again).meta["run_id"] == load(run10).meta["run_id"]


def test_fixed_walls_run_or_are_refused_before_any_work(engine, tmp_path):
    """YADE moves fixed-wall particles with the wall; LIGGGHTS' deck refuses them up front."""
    if engine.name == "liggghts":
        with pytest.raises(RequestError, match="sliding"):
            run(engine, Scene(L=6, walls="fixed"), Protocol(**SETTLE_ONLY), tmp_path)
        assert not list(tmp_path.iterdir())
        return
    r = load(run(engine, Scene(L=8, walls="fixed"), Protocol(theta_end=1.0, snapshots=(1.0,)), tmp_path))
    b0, b1 = r.bodies(0.0), r.bodies(1.0)
    ops = build_operators(Scene(L=8, walls="fixed"))
    n = ops.lat.n_sites
    row = (b1["j"] == 0).to_numpy()  # the turning xi-wall's particles: pushed out by theta i, nothing along it
    du = (b1[["ux", "uy"]].to_numpy() - b0[["ux", "uy"]].to_numpy())[row]
    np.testing.assert_allclose(du[:, 1], -1.0 * b1["i"].to_numpy()[row], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(du[:, 0], 0.0, atol=1e-6)
    col = ((b1["i"] == 0) & (b1["j"] > 0)).to_numpy()  # the other wall's particles stay
    assert np.abs(b1[["ux", "uy"]].to_numpy()[col] - b0[["ux", "uy"]].to_numpy()[col]).max() < 1e-9
    assert n == len(b1)


def test_eta_wall_rotation_mirrors(engine, cache):
    """Turning the eta-wall of the mirrored scene gives the mirrored onset, and the wall's own
    orientation says it turned by theta (the eta-wall starts at alpha0, not at 0)."""
    sc = Scene(L=8).mirrored()
    r = load(run(engine, sc, Protocol(theta_end=3.0, snapshots=()), cache))
    exact = simulate(Scene(L=8, kw=r.kw).mirrored(), theta_end=0.0).onset_theta_exact
    assert abs(r.onset() - exact) / exact < 0.01, (r.onset(), exact)
    # YADE integrates the eta-wall's orientation quaternion (at alpha0, far from the identity)
    # in increments of ~450 ulp per step; their rounding leaves it 0.08% off after 3 theta
    assert abs(r.meta["theta_from_wall_orientation"] - 3.0) < 3e-3


def test_request_and_meta_record_what_ran(engine, run10):
    req = json.loads((run10 / "request.json").read_text())
    meta = load(run10).meta
    assert req["engine"] == engine.name and req["scene"] == Scene(L=10).to_dict()
    assert meta["status"] == "done" and meta["engine_version"].startswith(engine.packages[0])


@pytest.mark.validate
def test_L30_onset_and_initial_N(engine, cache):
    """Default scene: onset within 1% of the rigid model's, initial N within 1% of the model with
    the DEM's walls, contact by contact."""
    r = load(run(engine, Scene(L=30), Protocol(theta_end=4.0, snapshots=(2.0, 4.0)), cache))
    exact = simulate(Scene(L=30), theta_end=0.0).onset_theta_exact
    assert abs(r.onset() - exact) / exact < 0.01, (r.onset(), exact)
    _, st = model_state(Scene(L=30, kw=r.kw))
    assert (np.abs(model_N(r) - st.N0) / np.abs(st.N0)).max() < 0.01


def test_paraview_series_of_a_dem_run_reads_back(engine, run10, tmp_path):
    """The DEM result as ParaView files, read back with meshio: one particle per lattice site at
    its reference centre, the contacts' N the engine's normal forces (N = -F_n), the slip the
    comparison's (dem_reference.mapping), the walls as their own piece."""
    import meshio

    from dem_reference.mapping import dem_fields
    from dem_reference.paraview import write_series

    r = load(run10)
    pvd = write_series(r, tmp_path / "pv")
    assert pvd.read_text().count("<DataSet") == 2 * len(r.thetas)
    m = meshio.read(tmp_path / "pv" / "theta_3.0000" / "particles.vtu")
    k = [c.type for c in m.cells].index("line")
    np.testing.assert_allclose(m.cell_data["N"][k], -r.contacts(3.0)["Fn"].to_numpy()[:90])
    ops = build_operators(Scene(L=10))
    np.testing.assert_allclose(m.cell_data["dPsi"][k], dem_fields(r, 3.0, ops)["dPsi"], atol=1e-12)
    np.testing.assert_allclose(m.points[:, 1], r.bodies(3.0)["j"] * np.sqrt(3) / 2, atol=1e-12)
    assert meshio.read(tmp_path / "pv" / "theta_3.0000" / "walls.vtu").cells[0].data.shape == (2, 2)


def test_native_vtk_files_when_asked(engine, tmp_path):
    """The engine's own VTK output (YADE's VTKExporter, LIGGGHTS' dump custom/vtk and mesh/vtk),
    legacy VTK files ParaView opens, one per requested frame, with every disk in them."""
    r = load(run(engine, Scene(L=6), Protocol(theta_end=1.0, snapshots=(1.0,)), tmp_path,
                 options=engine.make_options(vtk_every=25)))
    files = sorted(p for p in r.path.rglob("*.vtk") if ("disk" in p.name or "spheres" in p.name) and "boundingBox" not in p.name)
    assert len(files) == 3  # frames 0, 25 and 50 of the 0.02-theta history
    for f in files:
        head = f.read_text(errors="replace")[:2000]
        assert head.startswith("# vtk DataFile") and "POINTS 21 " in head, f
    assert not list(load(run(engine, Scene(L=6), Protocol(theta_end=1.0, snapshots=(1.0,)), tmp_path)).path.rglob("*.vtk"))


# the paper's scene (L = 100, mu = 0.5) to theta = 3, past its onset (2.2): a few minutes an engine
PAPER_REQUEST = ["--L", "100", "--mu", "0.5", "--theta-end", "3", "--snapshots", "1,2,3"]


@pytest.mark.validate
def test_a_killed_paper_scene_run_resumes_to_the_uninterrupted_result(engine, tmp_path):
    """As the L = 10 test, on the paper's scene: the uninterrupted run, then the same request
    killed at a random moment (up to a minute after its first checkpoint, which comes every
    0.2 min) and rerun; the result bit for bit (make validate)."""
    ref = subprocess.run(cli(engine, tmp_path / "reference", PAPER_REQUEST, "0.2"), capture_output=True, text=True,
                         timeout=3 * 3600, env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    assert ref.returncode == 0, ref.stderr[-3000:]
    reference = Path(json.loads(ref.stdout)["path"])
    kill_and_resume(engine, tmp_path / "resumed", reference, PAPER_REQUEST, "0.2", max_delay=60.0, timeout=3600.0)


# fine rows over most of the turn (the kill below lands among them); every engine's onset at L = 10 (2.4) is inside
FINE = (0.2, 3.0, 10)
FINE_REQUEST = ["--L", "10", "--theta-end", "3", "--snapshots", "1,3", "--history-fine", "0.2,3,10"]


@pytest.fixture(scope="module")
def fine10(engine, cache):
    """run10's request with fine history rows (FINE_REQUEST's, through the Python API)."""
    return run(engine, Scene(L=10), Protocol(**TURN, history_fine=FINE), cache)


def test_fine_history_rows_land_on_the_protocols_thetas_and_leave_the_coarse_rows(engine, run10, fine10):
    """``history_fine``: a row at every theta ``Protocol.history_thetas`` names (every engine the
    same), and at the coarse thetas before the onset the rows of the run without fine rows: the
    wall turns the same (YADE lands on more angles, LIGGGHTS' step count per row is rounded to a
    multiple of 10), so the largest Coulomb ratio agrees to 1e-3. The first contact's onset, read
    off rows 0.002 apart, lies within a coarse row of the one read off rows 0.02 apart."""
    p = Protocol(**TURN, history_fine=FINE)
    fine, coarse = load(fine10), load(run10)
    h, h0 = fine.history(), coarse.history()
    np.testing.assert_allclose(h["theta"], (0.0,) + p.history_thetas(), rtol=0, atol=1e-12)
    assert len(h) == len(h0) + 9 * 140  # 140 coarse intervals in the window, 9 more rows in each
    assert coarse.onset() is not None and abs(fine.onset() - coarse.onset()) <= Protocol().history_dtheta
    before = h0[h0["theta"] < coarse.onset()]  # deterministic there; past it slips pick their contacts
    at = h.set_index(h["theta"].round(9)).loc[before["theta"].round(9)]
    np.testing.assert_allclose(at["max_ratio"].to_numpy(), before["max_ratio"].to_numpy(), rtol=0, atol=1e-3)


def test_a_run_killed_among_its_fine_rows_resumes_to_the_uninterrupted_result(engine, tmp_path, fine10):
    """The same request from the command line, killed at a random moment after its first
    checkpoint and rerun: the result equals the uninterrupted one bit for bit (LIGGGHTS resumes
    in a chunk that dumps at the fine cadence)."""
    if engine.name == "yade":
        pytest.skip("YADE's fine rows are entries of the one event list its checkpoint indexes, as the coarse ones: "
                    "test_a_killed_run_resumes_to_the_uninterrupted_result covers its resume")
    kill_and_resume(engine, tmp_path / "resumed", fine10, FINE_REQUEST)
