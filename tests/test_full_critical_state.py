"""Sec. 4's critical state (eqs. (30)-(34)) in the full lattice model, on a torus of the scene's
lattice (linmodel.periodic). The expected values come from elsewhere: the torus' response against
the triangle's (build_operators) in the interior of a big scene, eq. (22)'s rotation for a uniform
slip, and eq. (33)'s threshold and its sign range 0 < beta < mu'."""
import numpy as np
import pytest

from linmodel import Scene
from linmodel.operators import build_operators
from linmodel.periodic import periodic_lattice, periodic_operators
from linmodel.reduced import band_gain, beta_c, stability_threshold
from linmodel.reduced.checks import (
    full_band_torus,
    full_critical_state_growth,
    full_critical_state_threshold,
    lattice_band,
    scene_at,
)
from linmodel.solver import LinearSolver

MUP = 2.236  # the paper's Fig. 3: mu = 0.5, k_t = 0.1


def _response(ops, c):
    """N and T on every contact for a unit slip on contact c, from the operators' own equilibrium."""
    Psi = np.zeros(ops.lat.n_contacts)
    Psi[c] = 1.0
    q = ops.P @ LinearSolver(ops.K).solve(ops.Bpsi @ Psi)
    return ops.BN @ q, ops.BT @ q + ops.sgn * Psi


def test_torus_contacts_are_the_lattice_neighbours():
    """Every site has two xi and two eta contacts, and the eta contact over the top row lands
    ``shift`` columns back on row 0 (the period ``(shift, n_j)``)."""
    lat = periodic_lattice(6, 5, shift=2)
    assert lat.n_contacts == 2 * lat.n_sites
    assert (np.bincount(np.r_[lat.c1, lat.c2], minlength=lat.n_sites) == 4).all()
    top = lat.is_eta & (lat.j[lat.c1] == 4)
    assert (lat.j[lat.c2[top]] == 0).all()
    assert ((lat.i[lat.c1[top]] - lat.i[lat.c2[top]]) % 6 == 2).all()


def test_torus_response_equals_the_triangles_in_the_interior_of_a_big_scene():
    """A unit slip on one eta contact, 30 steps from every wall and the free surface of an L = 90
    triangle (the model's own build_operators), and in the middle of a 48 x 48 torus: N and T on
    the 7 x 7 patch of contacts around it agree within 1% of the largest (the far boundaries differ)."""
    sc = Scene(L=90, kt=0.1, mu=0.5)
    ops = build_operators(sc)
    lat = ops.lat
    i0 = j0 = 30
    N, T = _response(ops, lat.contact_id(i0, j0, "eta"))
    n = 48
    po = periodic_operators(sc, n, n)
    pl = po.lat
    N2, T2 = _response(po, int(np.flatnonzero(pl.is_eta & (pl.c1 == pl.index[n // 2, n // 2]))[0]))
    ci, cj = lat.contact_ij()
    pi, pj = pl.contact_ij()
    a, b = [], []
    for di in range(-3, 4):
        for dj in range(-3, 4):
            for e in (False, True):
                a.append(np.flatnonzero((ci == i0 + di) & (cj == j0 + dj) & (lat.is_eta == e))[0])
                b.append(np.flatnonzero((pi == n // 2 + di) & (pj == n // 2 + dj) & (pl.is_eta == e))[0])
    for full, torus in ((N, N2), (T, T2)):
        assert np.abs(full[a] - torus[b]).max() < 0.01 * np.abs(full[a]).max()


def test_critical_state_is_at_the_limit_and_a_uniform_slip_is_eq_22s_cushion():
    """The base state puts every eta contact at eq. (14)'s equality and the xi contacts inside; a
    uniform extra slip on the eta contacts turns every particle by -psi/2 (eq. (22) with uniform
    v'), so it moves every T by psi/2 and N not at all: margin psi/2 everywhere, the '1' of eq. (33)."""
    ops = periodic_operators(scene_at(MUP, 0.1), 24, 32, shift=5)
    r = full_critical_state_threshold(ops, lattice_band(ops, 0.6, 2.0))
    assert r["eta_base_margin"] < 1e-12 and r["xi_base_margin"] > 1.0
    assert r["m_uniform_min"] == pytest.approx(0.5, rel=1e-6)
    assert r["m_uniform_max"] == pytest.approx(0.5, rel=1e-6)


@pytest.fixture(scope="module")
def torus_at_beta_c():
    ops, beta = full_band_torus(scene_at(MUP, 0.1), beta_c(MUP), n_i=48, n_j=64)
    return ops, beta, lattice_band(ops, beta, 2.0), LinearSolver(ops.K)


def test_full_threshold_at_beta_c_is_eq_34s_minimum(torus_at_beta_c):
    """At beta_c (k_t = 0.1, a band two columns wide) the full model's threshold is eq. (33)'s
    1/beta_c^2 within 5% (eq. (27)'s FFT gives it to 1e-4; the rest is the lattice and k_t)."""
    ops, beta, band, lin = torus_at_beta_c
    thr = full_critical_state_threshold(ops, band, solver=lin)["threshold"]
    assert thr == pytest.approx(float(stability_threshold(beta, MUP)), rel=0.05)


def test_full_loop_grows_above_eq_33s_threshold_and_not_below(torus_at_beta_c):
    """The full model's own loop at fixed theta from its critical state: at 0.7 of eq. (33)'s
    threshold nothing slips; at 1.3 of it the peak grows in every iteration, by about
    (1 + G)/2 per iteration (G of eqs. (31)-(32): the full loop holds the rotations), and no xi
    contact slips."""
    ops, beta, band, lin = torus_at_beta_c
    thr33 = float(stability_threshold(beta, MUP))
    below = full_critical_state_growth(ops, band, 0.7 * thr33, iterations=20, solver=lin)
    assert below["iterations_moved"] == 0 and below["growth"] == 1.0
    above = full_critical_state_growth(ops, band, 1.3 * thr33, iterations=20, solver=lin)
    assert above["iterations_moved"] == 20 and above["growth"] > 50 and above["xi_broken"] == 0
    assert above["rate"] == pytest.approx((1 + float(band_gain(beta, MUP))) / 2, rel=0.1)


@pytest.mark.parametrize("mup, beta", [(1.0, -0.5), (MUP, -0.2)])
def test_bands_of_negative_slope_never_grow(mup, beta):
    """eq. (33) has a threshold only for 0 < beta < mu'; for -1/mu' < beta < 0 the gain G of
    eq. (32) is in (0, 1), so neither the peak nor the troughs can break: a band leaning the other
    way is screened at every amplitude in the full model too (no finite threshold, nothing moves
    at peak/mean 9)."""
    ops, b = full_band_torus(scene_at(mup, 0.1), beta, n_i=48, n_j=64)
    assert 0 < float(band_gain(b, mup)) < 1
    band = lattice_band(ops, b, 2.0)
    lin = LinearSolver(ops.K)
    assert full_critical_state_threshold(ops, band, solver=lin)["threshold"] == np.inf
    assert full_critical_state_growth(ops, band, 9.0, iterations=5, solver=lin)["iterations_moved"] == 0
