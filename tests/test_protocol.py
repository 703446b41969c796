"""The protocol's checks and what each engine makes of it (no engine is run here)."""
from __future__ import annotations

import json

import numpy as np
import pytest
from engine_helpers import deck_text

import dem_reference
from comparisons.driver import engine_protocols, snapshot_thetas
from dem_reference import Protocol, ProtocolError
from dem_reference.liggghts.options import DeckError
from dem_reference.yade.script import script_params
from linmodel import Scene


@pytest.mark.parametrize("bad", [dict(rate_fast=0.0), dict(rate_fast=-1e-8), dict(near_limit=0.0),
                                 dict(near_limit=1.0), dict(relax_unbalanced=-1.0), dict(control_t0=0.0),
                                 dict(event_unbalanced=float("nan"))])
def test_state_driven_parameters_are_checked(bad):
    with pytest.raises(ProtocolError):
        Protocol(**bad)


def test_yade_script_gets_the_control_in_iterations():
    p = Protocol(rate_fast=2e-8, control_t0=20.0, relax_unbalanced=2e-5, relax_max_t0=100.0)
    P = script_params(Scene(L=10), p, dem_reference.get_engine("yade").Options())
    assert P["rate_fast"] == 2e-8 and P["relax_unbalanced"] == 2e-5
    t0 = p.units.t0
    assert P["control_every"] == round(20.0 * t0 / P["dt_turn"])
    assert P["relax_max_iterations"] == round(100.0 * t0 / P["dt_turn"])


def test_liggghts_refuses_a_state_driven_wall():
    for kw in (dict(rate_fast=2e-8), dict(relax_unbalanced=1e-5)):
        with pytest.raises(DeckError, match=next(iter(kw))):
            deck_text(Scene(L=6), Protocol(theta_end=1.0, snapshots=(), **kw))


def test_comparison_rates_by_scene_size():
    """YADE slows the sliding phase to a quarter of the default up to L = 50 and keeps the
    (size-slowed) default above; an explicit factor is honoured; LIGGGHTS keeps one rate."""
    yade, lig = dem_reference.get_engine("yade"), dem_reference.get_engine("liggghts")
    for L, factor in ((30, 0.25), (100, 1.0)):
        sc = Scene(L=L)
        base = dem_reference.default_protocol(sc)
        p = engine_protocols(sc, [yade, lig], 20.0, snapshot_thetas(20.0), None)
        assert p["yade"].rate == pytest.approx(factor * base.rate)
        assert p["yade"].rate_elastic == (None if factor == 1.0 else base.rate)
        assert p["liggghts"].rate == base.rate and p["liggghts"].rate_elastic is None
    p = engine_protocols(Scene(L=100), [yade], 20.0, snapshot_thetas(20.0), 0.5)["yade"]
    assert p.rate == pytest.approx(0.5 * dem_reference.default_protocol(Scene(L=100)).rate)


@pytest.mark.parametrize("kn", [1e8, 1e9, 1e10])
def test_a_stiffness_other_than_the_default_reaches_both_engines_with_its_own_rate(kn):
    """Units with another k_n: the protocol's default rate, the size-slowed default and what each
    engine is given are the same theta per elastic time ``sqrt(m/k_n)`` (a rate fixed for
    k_n = 1e9 would be sqrt(k_n / 1e9) too fast there), and the engines get that k_n and a time
    step scaled with the elastic time (the k_n ladder, benchmarks/bench_dem_kn.py)."""
    from dem_reference import Units
    from dem_reference.geometry import Geometry
    from dem_reference.liggghts.context import deck_context
    from dem_reference.liggghts.layout import DeckGeometry
    from dem_reference.protocol import RATE_T0

    units = Units(kn=kn)
    p = Protocol(units=units, theta_end=1.0, snapshots=())
    assert units.theta_per_t0(p.rate) == pytest.approx(RATE_T0, rel=1e-12)
    big = dem_reference.default_protocol(Scene(L=100), units=units)
    assert units.theta_per_t0(big.rate) == pytest.approx(RATE_T0 * 50 / 100, rel=1e-12)
    sc = Scene(L=6)
    ref = Protocol(theta_end=1.0, snapshots=())
    P, P9 = (script_params(sc, q, dem_reference.get_engine("yade").Options()) for q in (p, ref))
    assert P["kn"] == kn and P["rate"] == p.rate
    assert P["dt_turn"] / units.t0 == pytest.approx(P9["dt_turn"] / ref.units.t0, rel=1e-12)
    lig = dem_reference.get_engine("liggghts")
    c, c9 = (deck_context(DeckGeometry(Geometry(sc, q), lig.Options())) for q in (p, ref))
    # the deck turns at the rate rounded to whole steps per history row: the same rounding at any k_n
    assert units.theta_per_t0(c.omega) == pytest.approx(ref.units.theta_per_t0(c9.omega), rel=1e-9)
    assert units.theta_per_t0(c.omega) == pytest.approx(RATE_T0, rel=1e-2)
    assert c.dt / units.t0 == pytest.approx(c9.dt / ref.units.t0, rel=1e-12)
    assert f"{kn:g}" in deck_text(sc, p)


def test_yade_settles_to_a_tolerance_tightened_with_L_above_30_and_liggghts_to_a_hundredth():
    """YADE's comparison protocol settles to 1e-5 x 30 / L above L = 30 (3e-6 at L = 100, the
    settle_tol ladder's value that brings the pre-onset T within 0.5%), the default at and
    below L = 30; its uncertainty variants and its script inherit it. LIGGGHTS settles to a
    hundredth of the protocol's tolerance from L = 30 up (1e-7: its own check leaves a remainder
    that offsets T, docs/dem_protocol.md), loosened as (30 / L)^2 below (its floor is higher
    there), its variants and its deck too."""
    yade, lig = dem_reference.get_engine("yade"), dem_reference.get_engine("liggghts")
    default = Protocol().settle_tol
    assert default == 1e-5
    for L, want in ((10, default), (30, default), (60, 5e-6), (100, 3e-6)):
        p = engine_protocols(Scene(L=L), [yade, lig], 20.0, snapshot_thetas(20.0), None)
        assert p["yade"].settle_tol == want, L
        for _, q, opts in yade.uncertainty_variants(p["yade"], yade.Options()):
            assert q.settle_tol == want
        assert script_params(Scene(L=L), p["yade"], yade.Options())["settle_tol"] == want
        lig_want = 9e-7 if L == 10 else 1e-7  # (30 / L)^2 times a hundredth below L = 30
        assert p["liggghts"].settle_tol == lig_want, L
        for _, q, _ in lig.uncertainty_variants(p["liggghts"], lig.Options()):
            assert q.settle_tol == lig_want
        assert f"settle_tol   index {lig_want:.17g} " in deck_text(Scene(L=L), p["liggghts"])
    tight = Protocol(settle_tol=3e-5)  # a user's own tolerance is scaled, not replaced
    assert lig.comparison_protocol(tight, 1.0, Scene(L=30)).settle_tol == 3e-7
    # never looser than the protocol's own (L = 3: (30 / 3)^2 / 100 = 1)
    assert lig.comparison_protocol(Protocol(), 1.0, Scene(L=3)).settle_tol == 1e-5


# --- history_fine: rows closer together where the onsets are read off --------------------------
@pytest.mark.parametrize("fine,needle", [((0.41, 0.6, 10), "multiples"), ((0.6, 0.4, 10), "theta_from < theta_to"),
                                         ((0.4, 0.6, 1), ">= 2"), ((0.4, 0.6, 2.5), ">= 2"),
                                         ((0.4, 30.0, 10), "theta_end"), ((0.4, 0.6), "(theta_from, theta_to, per)")])
def test_a_fine_history_window_is_checked(fine, needle):
    with pytest.raises(ProtocolError, match=needle if needle[0] != "(" else r"\(theta_from"):
        Protocol(history_fine=fine)


def test_the_history_thetas_are_the_coarse_rows_and_the_window_at_its_spacing():
    # the closed form: 0.02 apart to theta_end = 1, 0.002 apart strictly inside (0.4, 0.6)
    p = Protocol(theta_end=1.0, snapshots=(1.0,), history_fine=(0.4, 0.6, 10))
    coarse = [round(0.02 * k, 12) for k in range(1, 51)]
    fine = [round(0.4 + 0.002 * j, 12) for j in range(1, 100)]
    assert list(p.history_thetas()) == sorted(set(coarse) | set(fine))
    assert Protocol(theta_end=1.0, snapshots=(1.0,)).history_thetas() == tuple(coarse)
    assert Protocol(history_fine=[0.4, 0.6, 10]).to_dict()["history_fine"] == [0.4, 0.6, 10]  # a request's JSON


def test_the_comparisons_fine_window_spans_a_tenth_either_side_of_the_models_elastic_onset():
    from dem_reference.protocol import history_fine_around
    p = Protocol()
    assert history_fine_around(0.5351, p) == (0.48, 0.6, 10)  # 0.4816 down, 0.5886 up, to 0.02
    assert history_fine_around(2.1964, p) == (1.96, 2.42, 10)
    assert history_fine_around(None, p) == () and history_fine_around(float("inf"), p) == ()
    assert history_fine_around(19.5, p) == (17.54, 20.0, 10)  # cut at theta_end
    # the driver's: around the onset of the model with the DEM's walls, for every engine alike
    for L, mu, onset in ((10, 0.5, 2.41796), (30, 0.1, None)):
        prot = engine_protocols(Scene(L=L, mu=mu), [dem_reference.get_engine(e) for e in ("yade", "liggghts")],
                                20.0, snapshot_thetas(20.0), None)
        fines = {q.history_fine for q in prot.values()}
        assert len(fines) == 1
        (a, b, per), = fines
        assert per == 10 and b - a >= 0.2 * (onset or 0)
        if onset:
            assert a <= 0.9 * onset <= a + 0.02 and b - 0.02 <= 1.1 * onset <= b


def test_a_deck_without_fine_rows_is_the_deck_written_before_them():
    # a protocol without fine rows runs what the committed results ran: the deck's text is unchanged
    text = deck_text(Scene(L=10), Protocol(theta_end=3.0, snapshots=(1.0, 3.0)))
    assert "dump_modify     d_atoms every" not in text and "n_hf" not in text and "if \"${k} >=" not in text
    fine = deck_text(Scene(L=10), Protocol(theta_end=3.0, snapshots=(1.0, 3.0), history_fine=(2.1, 2.7, 10)))
    assert fine.count("dump_modify d_atoms every ${n_hf}") == 1 and "n_hf equal ${n_h}/10" in fine


def test_fine_rows_in_the_turns_last_part_chunk_dump_there_too():
    # theta_end 3.1: 15 whole chunks of 10 rows and 5 rows after them; a window into those rows
    # sets the fine cadence for them, and the deck plans a frame for every fine row
    from dem_reference.geometry import Geometry
    from dem_reference.liggghts.layout import DeckGeometry
    from dem_reference.liggghts.options import LiggghtsOptions

    p = Protocol(theta_end=3.1, snapshots=(1.0, 3.1), history_fine=(2.9, 3.1, 10))
    text = deck_text(Scene(L=10), p)
    rest = text[text.index("n_rest equal"):]
    assert "dump_modify     d_atoms every ${n_hf}" in rest.split("run ")[0]
    dg = DeckGeometry(Geometry(Scene(L=10), p), LiggghtsOptions())
    assert dg.fine_chunks() == (15, 16)
    planned = dg.frame_steps()
    assert set(p.history_thetas()) <= {round(t, 12) for t in planned.values()}
    n_h = dg.turning_plan()[0]
    assert n_h % 10 == 0 and len(planned) == 156 + 9 * 15  # chunk 15 and the rest: 15 rows, 10 frames each


@pytest.mark.parametrize("bad", [-1e-3, float("nan"), 2.0, "x"])
def test_a_start_jitter_outside_zero_to_one_unit_is_refused(bad):
    with pytest.raises(ProtocolError, match="start_jitter"):
        Protocol(start_jitter=bad)


def test_without_jitter_the_inputs_and_the_key_are_those_of_the_runs_made_before_it():
    """start_jitter = 0 leaves the protocol's dict (part of every run's cache key) and both
    engines' inputs as they were; with it, both engines start every disk off by the same offsets,
    of the asked size (the sample's standard deviation within 10% over the L = 30 scene's 465
    disks), from the lattice or from the model's state alike."""
    yade, lig = dem_reference.get_engine("yade"), dem_reference.get_engine("liggghts")
    assert "start_jitter" not in Protocol().to_dict()
    assert Protocol(start_jitter=1e-3).to_dict()["start_jitter"] == 1e-3
    scene = Scene(L=30)
    for settle_start in ("lattice", "model"):
        p0 = Protocol(settle_start=settle_start)
        p1 = p0.replace(start_jitter=1e-3)
        y0, y1 = (next(iter(yade.inputs(scene, p, yade.Options()).values())) for p in (p0, p1))
        assert ("START = None" in y0) == (settle_start == "lattice") and "START = [" in y1
        start = lambda text: np.array(json.loads(text.split("START = ", 1)[1].split("\n", 1)[0]))  # noqa: E731
        dy = start(y1).reshape(-1, 2) - (0.0 if settle_start == "lattice" else start(y0).reshape(-1, 2))
        l0, l1 = (lig.inputs(scene, p, lig.Options())["lattice.data"] for p in (p0, p1))
        xy = [np.array([[float(v) for v in ln.split()[4:6]] for ln in t.split("Atoms")[1].strip().splitlines()])
              for t in (l0, l1)]
        # LIGGGHTS' frame turns the model's: compare the offsets' sizes, disk by disk, to a few ulp
        # of its coordinates (up to ~40 here: 7e-15), what a difference of two positions can carry
        dl = xy[1] - xy[0]
        unit = Protocol().units.displacement
        np.testing.assert_allclose(np.hypot(*dl.T), np.hypot(*dy.T), rtol=0, atol=2e-14)
        assert abs(dy.std() / (1e-3 * unit) - 1) < 0.1
    # every engine's variants carry the round-off one
    for e in (yade, lig):
        labels = {label: q for label, q, _ in e.uncertainty_variants(Protocol(), e.Options())}
        assert labels["disks started off their sites by 0.001 m g / k_n"].start_jitter == 1e-3
