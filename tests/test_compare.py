"""The comparison: measures on synthetic fields with known answers (more in test_measures.py; the
mapping in test_mapping.py), and the model against real YADE (small scene here, the default
scene in ``make validate``)."""
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from standin_engine import StandInEngine

import dem_reference
from comparisons import measures as M
from comparisons.compare import TOL
from linmodel import Scene, simulate
from linmodel.coulomb import onset_from_ratio_history
from linmodel.lattice import make_lattice

HAVE_YADE = shutil.which("yade") is not None


def test_zone_orientation_of_synthetic_zones():
    """A zone along an eta column is at 0 degrees to eta; one along the free surface at
    180 - alpha0 = 120 deg, i.e. 60 degrees as an axis; a tilted one in between."""
    L, a0 = 30, np.radians(60)
    lat = make_lattice(L)
    ci, cj = lat.contact_ij()
    inc = np.zeros(lat.n_contacts)
    col = lat.is_eta & (ci == 10) & (cj >= 5) & (cj <= 15)
    inc[col] = 1.0
    clusters, mean = M.zone_orientation(lat, a0, inc)
    assert len(clusters) == 1 and clusters[0]["size"] == 11 and mean == pytest.approx(0.0, abs=1e-5)
    inc[:] = 0
    surf = lat.is_eta & (ci + cj == L - 2) & (ci >= 5) & (ci <= 20)
    inc[surf] = 1.0
    _, mean = M.zone_orientation(lat, a0, inc)
    assert mean == pytest.approx(60.0, abs=1e-6)
    an = M.correlation_anisotropy(lat, inc)
    assert an["surface"] > an["eta"] and an["surface"] > an["xi"]
    inc[:] = 0
    inc[col] = 1.0
    an = M.correlation_anisotropy(lat, inc)
    assert an["eta"] > 0.8 and an["xi"] == 0


def test_small_clusters_and_weak_increments_are_ignored():
    lat = make_lattice(20)
    inc = np.zeros(lat.n_contacts)
    eta = np.nonzero(lat.is_eta)[0]
    inc[eta[:3]] = 1.0  # 3 contacts: below the cluster size of 4
    inc[eta[50:60]] = 0.1  # below 0.2 of the largest
    clusters, mean = M.zone_orientation(lat, np.radians(60), inc)
    assert clusters == [] and mean is None


def test_jaccard_and_onset_from_ratio_history():
    a = np.array([1, 1, 0, 0], bool)
    b = np.array([1, 0, 1, 0], bool)
    assert M.jaccard(a, b) == pytest.approx(1 / 3)
    assert M.jaccard(a & False, b & False) == 1.0
    th = np.linspace(0, 4, 41)
    assert onset_from_ratio_history(th, th / 2.5) == pytest.approx(2.5, abs=1e-12)
    assert onset_from_ratio_history(th, th / 10) is None


def _all_asserted_rows_pass(rows):
    bad = [r for r in rows if r.ok is False]
    return bad


@pytest.mark.dem
@pytest.mark.skipif(not HAVE_YADE, reason="YADE is not installed (apt-get install -y yade)")
def test_model_against_yade_small_scene(tmp_path):
    """L = 10, theta 0..6, with the real engine and every side's variants: every asserted measure
    passes, against the rigid-wall model and against the model with the DEM's wall stiffness; the
    uncertainties come from the variants (the model's six runs, YADE's four)."""
    from comparisons.driver import run_compare

    s = run_compare(Scene(L=10), engines=("yade",), theta_end=6.0, out=tmp_path / "cmp",
                    cache=tmp_path / "dem", progress=False)
    assert (tmp_path / "cmp" / "report.md").exists() and (tmp_path / "cmp" / "slip_maps.png").exists()
    assert len(s["variants"]["YADE"]) == 3 and len(s["variants"]["model, rigid walls"]) == 5
    for comp in s["comparisons"]:
        failed = [r for r in comp["rows"] if r["status"] != "pass" and r["status"] != "reported"]
        assert not failed, (comp["a"], comp["b"], failed)
        assert comp["asserted"] >= 15 and comp["passed"] == comp["asserted"]
        assert any(r["u_b"] > 0 for r in comp["rows"] if r["status"] != "reported")
        onset = next(r for r in comp["rows"] if r["measure"] == "onset theta")
        assert abs(onset["diff"]) <= TOL["onset_rel"]


@pytest.mark.validate
@pytest.mark.dem
@pytest.mark.skipif(not HAVE_YADE, reason="YADE is not installed (apt-get install -y yade)")
def test_default_scene_model_against_dem(tmp_path):
    """The default scene of `make compare` (L = 30, paper parameters, theta 0..20): the paper's
    rigid-wall model and the elastic-wall model against YADE and (when installed) LIGGGHTS with
    walls 100 times stiffer than the disks, and engine against engine: every asserted row passes
    but the README's findings on this scene (the model's late slipped set at theta = 14 against
    both engines, the rigid-wall model's total slip at theta = 16 against YADE), which fail."""
    from comparisons.driver import run_compare

    engines = ("yade", "liggghts") if shutil.which("liggghts") else ("yade",)
    s = run_compare(Scene(L=30), engines=engines, theta_end=20.0, out=tmp_path / "cmp", progress=False)
    assert len(s["comparisons"]) == (5 if len(engines) == 2 else 2)
    findings = {"slipped set Jaccard distance, theta=14", "total slip, theta=16"}
    for comp in s["comparisons"]:
        failed = {r["measure"] for r in comp["rows"] if r["ok"] is False}
        assert failed <= (findings if comp["a"].startswith("model") else set()), (comp["a"], comp["b"], failed)
        assert comp["asserted"] >= 50


@pytest.mark.dem
@pytest.mark.skipif(not (HAVE_YADE and shutil.which("liggghts")), reason="needs YADE and LIGGGHTS (apt-get install -y yade liggghts)")
def test_three_way_small_scene(tmp_path):
    """ENGINE=all on L = 10: model-YADE, model-LIGGGHTS and YADE-LIGGGHTS, every asserted row passes."""
    from comparisons.driver import run_compare

    s = run_compare(Scene(L=10), engines=("yade", "liggghts"), theta_end=6.0, out=tmp_path / "cmp",
                    cache=tmp_path / "dem", progress=False, variants=False)
    assert len(s["comparisons"]) == 5 and s["engines_side_by_side"]
    md = (tmp_path / "cmp" / "report.md").read_text()
    head = md.split("## Headline measures")[1].split("\n| measure | target | ")[1].splitlines()[0]
    assert head.count(" vs ") == 5  # every pair side by side in the headline table
    assert "the engines ran side by side" in (tmp_path / "cmp" / "report.md").read_text()
    # the split a user waits for: every run with its time, the model side against the DEM side
    runs = s["each_run_seconds"]
    assert {r["side"] for r in runs} == {"model", "yade", "liggghts"} and all(r["seconds"] > 0 for r in runs)
    # YADE's run loads the settling made once for its scene, whose time is a row of its own
    (settling,) = [r for r in runs if "its settling" in r["run"]]
    assert settling["side"] == "yade" and settling["run"] == "YADE, its settling (shared by 1 run)"
    dem_runs = [r["seconds"] for r in runs if r["side"] != "model"]
    assert max(dem_runs) <= s["engines_seconds"] <= s["total_seconds"]
    assert 0 < s["model_side_seconds"] <= s["total_seconds"]
    assert f"The model side (every model run) took {s['model_side_seconds']:.1f} s" in md
    # how each engine's wall met the history rows is on record (a later change of it shows)
    assert s["driving"] == {e: dem_reference.get_engine(e).driving for e in ("yade", "liggghts")}
    assert f"its wall {s['driving']['yade']}" in md and f"its wall {s['driving']['liggghts']}" in md
    for comp in s["comparisons"]:
        failed = [r for r in comp["rows"] if r["ok"] is False]
        assert not failed, (comp["a"], comp["b"], failed)


@pytest.mark.dem
@pytest.mark.skipif(not HAVE_YADE, reason="YADE is not installed (apt-get install -y yade)")
def test_model_against_yade_with_fixed_walls(tmp_path):
    """Fixed walls on both sides (the DEM moves each wall particle with its wall point, the
    model prescribes their translation and leaves the wall-row contacts out): L = 10, theta
    0..6, every asserted measure within its tolerance, the onset at the free surface."""
    from comparisons.driver import run_compare

    s = run_compare(Scene(L=10, walls="fixed"), engines=("yade",), theta_end=6.0, out=tmp_path / "cmp",
                    cache=tmp_path / "dem", progress=False, variants=False)
    (comp,) = s["comparisons"]  # no elastic-wall variant: a fixed wall has no stiffness to match
    failed = [r for r in comp["rows"] if r["ok"] is False]
    assert not failed and comp["asserted"] >= 15, failed
    rows = {r["measure"]: r for r in comp["rows"]}
    assert abs(rows["onset theta"]["diff"]) <= TOL["onset_rel"]
    first = [c for c in s["claims"] if c["claim"].startswith("first slip at the free surface")]
    assert len(first) == 2 and all(c["holds"] and c["value"] <= 1 for c in first), first



# A stand-in engine that fails as soon as the YADE run beside it has written a checkpoint
WAIT_THEN_FAIL = """import glob, sys, time
while not glob.glob(sys.argv[1] + "/yade-*.running-*/checkpoint/state-*.json"):
    time.sleep(0.05)
print("stand-in engine: failing on purpose")
sys.exit(1)
"""


class FailingEngine(StandInEngine):
    name, title = "failing", "FAILING"

    def inputs(self, scene, protocol, options):
        return {"fail.py": WAIT_THEN_FAIL}

    def command(self, work, options, resume=None):
        return [sys.executable, str(work / "fail.py"), str(work.parent)]


@pytest.mark.dem
@pytest.mark.skipif(not HAVE_YADE, reason="needs YADE (apt-get install -y yade)")
def test_a_failing_engine_beside_a_running_one_leaves_it_resumable(tmp_path):
    """Engines side by side: when one fails, the other is asked to checkpoint and stop (not
    killed), the error says what failed and that YADE's run is kept, checkpointed at a theta, and
    the same request then resumes it from there; no engine process is left running."""
    import dem_reference
    from comparisons.driver import run_compare
    from dem_reference import process

    prot = dem_reference.Protocol(theta_end=3.0, snapshots=(1.0, 2.0, 3.0))
    limits = dem_reference.RunLimits(checkpoint_minutes=0.005)
    with pytest.raises(dem_reference.DEMError) as e:
        run_compare(Scene(L=10), engines=(FailingEngine(), "yade"), theta_end=3.0, out=tmp_path / "cmp",
                    cache=tmp_path / "dem", progress=False, protocol=prot, limits=limits, variants=False)
    msg = str(e.value)
    assert msg.startswith("failing run failed") and "failing on purpose" in msg, msg
    kept = re.search(r"Kept: YADE checkpointed at theta = ([0-9.e+-]+) \((\S+)\)", msg)
    assert kept and "resumes the checkpointed ones" in msg, msg
    assert not process._RUNNING
    assert not (tmp_path / "cmp" / "report.md").exists()
    assert Path(kept.group(2)).is_dir()
    path = dem_reference.run("yade", Scene(L=10), prot, cache_dir=tmp_path / "dem", progress=False, limits=limits)
    assert dem_reference.load(path).meta["resumed_from_theta"][0] == pytest.approx(float(kept.group(1)), rel=1e-5)


def test_the_verdict_rule_of_vv20_on_hand_made_numbers():
    """E against max(T, 2u), not determined where u > T (ASME V&V 20, with the targets as floors)."""
    from comparisons.compare import FAIL, PASS, UNDETERMINED, decide

    T = 0.01
    assert decide(0.009, T, 0.0) == PASS and decide(-0.011, T, 0.0) == FAIL
    assert decide(0.015, T, 0.008) == PASS  # 2u = 0.016 widens the bound
    assert decide(0.017, T, 0.008) == FAIL
    assert decide(0.0, T, 0.0101) == UNDETERMINED and decide(5.0, T, 0.02) == UNDETERMINED
    assert decide(float("nan"), T, 0.0) == FAIL and decide(None, T, 0.0) == FAIL


def test_each_sides_uncertainty_is_the_spread_of_its_variants():
    """Variants widen the bound of the rows they move and no other; a side whose variants move a
    measure beyond its target makes that row not determined, never passing."""
    import dataclasses

    from comparisons.compare import PASS, UNDETERMINED, compare_sides, verdict
    from comparisons.sides import model_side

    snaps = [0.0] + [float(t) for t in range(1, 7)]
    run = lambda sc, **kw: model_side(simulate(sc, theta_end=6, dtheta=2e-3, snapshots=snaps, **kw), "x")  # noqa: E731
    a, b = run(Scene(L=12)), run(Scene(L=12))
    plain, _ = compare_sides(a, b)
    assert all(r.status == PASS for r in plain if r.asserted) and all(r.u == 0 for r in plain)
    # the same model with stiffer walls as a's variant: it moves the onset by a known amount
    v = run(Scene(L=12, kw=10.0))
    a.variants = [v]
    rows, _ = compare_sides(a, b)
    onset = next(r for r in rows if r.measure == "onset theta")
    want = np.std([a.onset, v.onset], ddof=1) / np.mean([a.onset, v.onset])  # the two's sample std, relative
    assert onset.u_a == pytest.approx(want, rel=1e-9) and onset.u_b == 0 and onset.u > 0
    # a made-up variant whose onset is 5% off: the onset is not determined to 1%
    a.variants = [dataclasses.replace(v, onset=1.07 * a.onset)]
    rows, _ = compare_sides(a, b)
    onset = next(r for r in rows if r.measure == "onset theta")
    assert onset.status == UNDETERMINED and onset.ok is False
    assert verdict(rows)["undetermined"] >= 1 and verdict(rows)["passed"] < verdict(rows)["asserted"]


def test_each_sides_value_is_the_mean_of_its_runs_and_a_distance_the_mean_over_pairs_of_runs():
    """E from every run of both sides, on hand-made runs: a scalar's E is of the means of each
    side's runs, a set's E the mean Jaccard distance over every pair of a run of each side (worked
    out by hand below); the reference runs' E is kept beside it; a side whose own run has no
    value gives no E (a failing row), whatever its variants have."""
    from types import SimpleNamespace as NS

    from comparisons.compare import FAIL, distance_row, value_row

    def side(vals, sets):
        runs = [NS(val=v, set=frozenset(x), variants=[]) for v, x in zip(vals, sets)]
        runs[0].variants = runs[1:]
        return runs[0]

    a = side([1.0, 1.2], [{1, 2, 3}, {1, 2, 4}])
    b = side([1.1, 1.3, 1.5], [{1, 2, 3}, {2, 3, 5}, {1, 2, 3}])
    r = value_row("x", a, b, lambda s: s.val, 0.5)
    assert (r.a, r.b) == (pytest.approx(1.1), pytest.approx(1.3))
    assert r.diff == pytest.approx(1.3 / 1.1 - 1) and r.diff_ref == pytest.approx(0.1)
    assert (r.a_ref, r.b_ref) == (1.0, 1.1)
    assert r.u_a == pytest.approx(np.std([1.0, 1.2], ddof=1) / 1.1)

    def jd(x, y):
        return 1 - len(x.set & y.set) / len(x.set | y.set)

    r = distance_row("set", a, b, jd, 0.9)
    # pairs (a1,b1) 0, (a1,b2) 1 - 2/4, (a1,b3) 0, (a2,b1) 1 - 2/4, (a2,b2) 1 - 1/5, (a2,b3) 1 - 2/4
    assert r.diff == pytest.approx((0 + 0.5 + 0 + 0.5 + 0.8 + 0.5) / 6) and r.diff_ref == 0.0
    a.val = None
    r = value_row("x", a, b, lambda s: s.val, 0.5)
    assert r.diff is None and r.status == FAIL


def test_the_zone_angle_leaves_the_surface_parallel_front_out():
    """Two clusters in one window: a zone along eta and a front along the free surface; the
    zones' angle is the zone's alone, the front's weight share is reported."""
    from comparisons import measures as M

    clusters = [dict(weight=1.0, angle=3.0, population="zone"), dict(weight=3.0, angle=60.0, population="front")]
    mean, front = M.zone_population(clusters)
    assert mean == pytest.approx(3.0) and front == pytest.approx(0.75)
    assert M.surface_angle(np.radians(60.0)) == pytest.approx(60.0)
    assert M.zone_population([dict(weight=1.0, angle=61.0, population="front")]) == (None, 1.0)
