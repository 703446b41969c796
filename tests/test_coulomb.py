"""Coulomb's rule (eq. (14)) checked from the state, not from what the update wrote, and the
functions of linmodel.coulomb on hand-made cases whose answers are worked out here."""
import numpy as np
import pytest
from independent_geometry import Geometry, sgn_paper

from linmodel import Scene, simulate
from linmodel.coulomb import (
    coulomb_limit,
    coulomb_ratio,
    coulomb_violation,
    onset_from_ratio_history,
    onset_per_contact,
    slip_update,
)
from linmodel.record import Recorder


@pytest.mark.parametrize("method", ["direct", "fast", "graded"])
def test_coulomb_holds_in_the_state_after_every_update(monkeypatch, method):
    """At every exact step: q is the equilibrium at the slips before the update (Psi_eq), so the
    tangential displacement after it is the geometric one of q plus the slip term of eqs. (6)-(7) with
    the new Psi. Where a contact slipped it sits on the limit with the sign it had; elsewhere it is
    within the limit and its slip did not move."""
    scene = Scene(L=16, mu=0.3, kt=0.2)
    geo = Geometry(scene.L, scene.alpha0)
    n, sgn = geo.n, sgn_paper(geo.is_eta)
    seen = dict(steps=0, slipped=0)
    step = Recorder.step

    def check(self, theta, info, hist, snap):
        if info["exact"]:
            q, Psi, Psi_eq = info["q"], info["Psi"], info["Psi_eq"]
            N, T_geo = geo.normal_and_tangential(geo.cartesian(q[:n], q[n : 2 * n]), q[2 * n :])
            T_before, T_after = T_geo + sgn * Psi_eq, T_geo + sgn * Psi
            lim = np.maximum(-scene.mu * N, 0.0) / scene.kt
            tol = 1e-11 * max(1.0, np.abs(T_geo).max())
            np.testing.assert_allclose(info["N"], N, atol=tol)
            np.testing.assert_allclose(info["T"], T_after, atol=tol)
            b = np.zeros(N.size, bool)
            b[info["broken"]] = True
            assert np.all(np.abs(T_before[b]) > lim[b])
            np.testing.assert_allclose(T_after[b], np.copysign(lim[b], T_before[b]), rtol=1e-12, atol=tol)
            assert np.all(np.abs(T_after[~b]) <= lim[~b] + tol)
            assert np.array_equal(Psi[~b], Psi_eq[~b])
            seen["steps"] += 1
            seen["slipped"] += int(b.sum())
        return step(self, theta, info, hist, snap)

    monkeypatch.setattr(Recorder, "step", check)
    grid = dict(dtheta=0.1, grading=0.05, dtheta_min=1e-3) if method == "graded" else dict(dtheta=2e-3)
    res = simulate(scene, theta_end=5, snapshots=[3, 5], method=method, **grid)
    assert res.summary["stepper"] == method
    assert seen["steps"] >= 20 and seen["slipped"] >= 50, seen


def test_slip_update_on_hand_made_contacts():
    mu, kt = 0.5, 0.1
    N = np.array([-1.0, -2.0, 0.5, -1.0, -1.0])
    T = np.array([3.0, -30.0, 0.1, 5.0, -7.0])
    sgn = np.array([-1.0, 1.0, -1.0, 1.0, -1.0])
    # limits mu |N| / kt = 5, 10, 0 (tension), 5, 5
    np.testing.assert_allclose(coulomb_limit(N, mu, kt), [5.0, 10.0, 0.0, 5.0, 5.0])
    broken, dPsi, T_new = slip_update(N, T, sgn, mu, kt)
    np.testing.assert_array_equal(broken, [False, True, True, False, True])  # 5.0 is on the limit: holds
    np.testing.assert_allclose(T_new, [3.0, -10.0, 0.0, 5.0, -5.0])
    # T moves by sgn dPsi (eqs. (6)-(7)), so dPsi = sgn (T_new - T)
    np.testing.assert_allclose(dPsi, [0.0, 20.0, 0.1, 0.0, -2.0])
    assert coulomb_violation(N, T, mu, kt) == pytest.approx(max(0.1 * 30 - 1.0, 0.1 * 0.1, 0.1 * 7 - 0.5))
    assert coulomb_violation(N, T_new, mu, kt) == 0.0


def test_coulomb_ratio_edge_cases():
    mu, kt = 0.5, 0.1
    N = np.array([-2.0, -2.0, 0.5, 0.5, 0.0, 0.0])
    T = np.array([5.0, -15.0, 0.0, 1e-3, 0.0, -2.0])
    np.testing.assert_array_equal(coulomb_ratio(N, T, mu, kt), [0.5, 1.5, 0.0, np.inf, 0.0, np.inf])
    # with mu = 0 every sheared contact is past its limit, an unsheared one is not
    np.testing.assert_array_equal(coulomb_ratio(np.array([-3.0, -3.0]), np.array([0.0, 1.0]), 0.0, kt), [0.0, np.inf])


def test_closed_form_onset_per_contact_reaches_the_limit_exactly():
    """Linear state N = N0 + theta N1, T = theta T1: the onset is where k_t |T| = -mu N."""
    mu, kt = 0.5, 0.1
    N0 = np.array([-1.0, -1.0, -3.0, 0.2, -1.0])
    N1 = np.array([0.5, -0.5, 0.0, 0.0, -2.0])
    T1 = np.array([2.0, -20.0, 1.0, 1.0, 1.0])
    th = onset_per_contact(N0, N1, T1, mu, kt)
    # slopes k_t|T1| + mu N1: 0.45, 1.75, 0.1, (tension at 0), -0.9 (never)
    np.testing.assert_allclose(th[:3], [0.5 / 0.45, 0.5 / 1.75, 1.5 / 0.1], rtol=1e-14)
    assert th[3] == 0.0 and th[4] == np.inf
    for c in range(3):
        assert kt * abs(th[c] * T1[c]) == pytest.approx(-mu * (N0[c] + th[c] * N1[c]), rel=1e-13)


def test_onset_from_ratio_history_finds_the_crossing_between_rows():
    th = np.round(np.arange(0, 4.0001, 0.1), 10)
    r = np.minimum(0.3 + th / 3.37, 1.0)  # reaches 1 at 0.7 * 3.37 = 2.359, held there (sliding)
    assert onset_from_ratio_history(th, r) == pytest.approx(2.359, abs=1e-12)
    # a jump above the line is not followed: the crossing stays between the rows around it
    r2 = r.copy()
    r2[th >= 2.3] = 1.0
    est = onset_from_ratio_history(th, r2)
    assert 2.2 <= est <= 2.3 and est == pytest.approx(2.3, abs=1e-12)
    assert onset_from_ratio_history(th, 0.5 + 0 * th) is None
    assert onset_from_ratio_history(th, np.r_[1.0, r[1:]]) == 0.0  # at the limit from the start
    assert onset_from_ratio_history(th, np.where(th >= 1.0, 1 - 1e-7, 0.5)) == pytest.approx(1.0)
