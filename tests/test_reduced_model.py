"""Sec. 4: the reduced solver against the paper's operator forms and closed forms, and the
full lattice model against the reduced equations (issue 16). Each expected value comes from
something other than the code under test: eqs. (22)-(24) written with I_i, eq. (25)'s uniform-shear
onset, eq. (29), eq. (33), the full model, or a synthetic field of known tilt and drift."""
import math

import numpy as np
import pytest

from linmodel import Scene
from linmodel.reduced import beta_c, stability_threshold
from linmodel.reduced.checks import (
    critical_state_growth,
    critical_state_threshold,
    field_decay,
    onset_by_depth,
    power_law_exponent,
    reduced_slip_line_field,
    scene_at,
    screening,
    slip_field_errors,
    slip_line_field,
)
from linmodel.reduced.operators import I_i, I_i_inv, d_i, d_im_d_ip, project_null_phi, reduced_grid, reduced_operators
from linmodel.reduced.solver import reduced_onset, simulate_reduced
from linmodel.zones import zone_measures

MUP = 2.236  # the paper's Fig. 3: mu = 0.5, k_t = 0.1


def eq22_phi(v_prime: np.ndarray, psi_node: np.ndarray) -> np.ndarray:
    """eq. (22) solved for phi on a block of complete rows (axis 0 = i): ``phi = I_i^{-1} (d_i v' - psi) / 2``.
    Only valid away from the i-boundaries (where the lattice truncates I_i differently)."""
    n = v_prime.shape[0]
    return 0.5 * I_i_inv(d_i(n) @ v_prime - psi_node, axis=0)


def eq24_residual(v_prime: np.ndarray, psi_node: np.ndarray, d: float) -> np.ndarray:
    """eq. (24) on a block (axis 0 = i, axis 1 = eta' nodes with spacing d), interior points only:
    ``(d_eta'^2 I_i + d_{i-} d_{i+}) v' + d_i psi``."""
    n = v_prime.shape[0]
    Iv = I_i(n) @ v_prime
    lap_eta = (Iv[:, 2:] - 2 * Iv[:, 1:-1] + Iv[:, :-2]) / d**2
    r = lap_eta + (d_im_d_ip(n) @ v_prime)[:, 1:-1] + (d_i(n) @ psi_node)[:, 1:-1]
    return r[1:-1]


def _bulk_block(g, y, psi, i_rng, m_rng):
    """v', phi and node-averaged psi on a rectangle of nodes that all exist."""
    n = g.n_nodes
    idx = g.index[np.ix_(np.arange(*i_rng), np.arange(*m_rng))]
    assert (idx >= 0).all()
    ec_above = -np.ones(n, dtype=np.int64)
    ec_above[g.ec_lo] = np.arange(g.ec_lo.size)
    ec_below = -np.ones(n, dtype=np.int64)
    ec_below[g.ec_hi] = np.arange(g.ec_lo.size)
    psi_node = 0.5 * (psi[ec_above[idx]] + psi[ec_below[idx]])
    return y[:n][idx], y[n:][idx], psi_node


def test_I_i_inverse_and_symbol():
    n = 40
    x = np.random.default_rng(0).standard_normal(n)
    np.testing.assert_allclose(I_i(n) @ I_i_inv(x), x, atol=1e-13)
    k = 2 * np.pi * 5 / n
    wave = np.cos(k * np.arange(n))
    # the symbol of eq. (23): 1 - sin^2(k/2) / 2 (interior points, away from the truncation)
    np.testing.assert_allclose((I_i(n) @ wave)[1:-1], (1 - 0.5 * np.sin(k / 2) ** 2) * wave[1:-1], atol=1e-13)


@pytest.mark.parametrize("form", ["eq24"])
def test_assembled_equilibrium_satisfies_eqs_22_and_24_in_the_bulk(form):
    """The solver minimizes a lattice energy; eqs. (22) and (24) are the paper's elimination of phi
    with I_i and I_i^{-1}. On smooth fields the two agree to O(d^2) in the eta' step d."""
    sc = Scene(L=40, kt=0.1, mu=0.5)
    res = {}
    for r in (3, 9):
        g = reduced_grid(sc, refine=r, N0="paper")
        ro = reduced_operators(g, form)
        eta_mid = g.d * (g.node_m[g.ec_lo] + 0.5)
        psi = np.sin(np.pi * g.ec_i / 9.0) * np.exp(-((eta_mid - 3.0) / 1.2) ** 2)
        y = ro.solve(1.5, psi)
        y[g.n_nodes:] = project_null_phi(g, y[g.n_nodes:])
        v, phi, psi_node = _bulk_block(g, y, psi, (6, 22), (r * 4, r * 12))
        r24 = eq24_residual(v, psi_node, g.d)
        scale = np.abs(np.gradient(psi_node, axis=0)).max()
        phi22 = eq22_phi(v, psi_node)
        # the lattice's soft checkerboard rotations (near the alternating null mode, end of Sec. 2)
        # are excited by the boundary rows and carry no T; a 2 x 2 mean removes them
        smooth = lambda a: 0.25 * (a[1:, 1:] + a[:-1, 1:] + a[1:, :-1] + a[:-1, :-1])  # noqa: E731
        dphi = smooth(phi)[6:-6] - smooth(phi22)[6:-6]  # I_i^{-1} of the cut block is exact 6 columns in
        res[r] = (np.abs(r24).max() / scale, np.abs(dphi).max() / np.abs(smooth(phi)).max())
    # both converge as d -> 0, faster than first order (3x finer: more than 4x smaller)
    assert res[9][0] < 1e-2 and res[3][0] / res[9][0] > 4, res
    assert res[9][1] < 1e-2 and res[3][1] / res[9][1] > 4, res


def test_onset_per_depth_tends_to_minus_N0prime_as_eps_to_0():
    """Sec. 4: with psi = 0, v' = -theta i solves eq. (24) with a flat free surface, so eq. (25) breaks
    at theta_c = -N'^0 = 2 mu g_eta depth / k_t. On the triangle the surface is a staircase of slope
    h' ~ eps in (i, eta') whose risers carry the shear, so the ratio of the onset to -N'^0 tends to
    1 only as eps -> 0 at fixed mu' -- in the full model and in the reduced solver -- and the two
    onsets approach each other faster than either approaches -N'^0. The first contact to break
    is an eta contact at the free surface."""
    dev_full, dev_red, gap = [], [], []
    for kt in (0.1, 0.01, 0.001):
        sc = scene_at(MUP, kt, L=30)
        rows, first, first_in = onset_by_depth(sc, depths=(2, 4, 8))
        assert first["dir"] == "eta" and first["depth"] == 1 and first_in["depth"] == 1
        g = reduced_grid(sc, refine=1)
        th_red, _ = reduced_onset(reduced_operators(g))
        inner = (g.ec_i >= 3) & (g.ec_j >= 3) & (g.ec_i <= sc.L - 4)
        red = [float(np.median((th_red / -g.N0p)[inner & (np.abs(g.ec_depth - r["depth"]) < 1e-9)])) for r in rows]
        full = [r["ratio_median"] for r in rows]
        dev_full.append(max(abs(x - 1) for x in full))
        dev_red.append(max(abs(x - 1) for x in red))
        gap.append(max(abs(a - b) for a, b in zip(full, red)))
    assert dev_full[0] > dev_full[1] > dev_full[2] and dev_full[2] < 0.08, dev_full
    assert dev_red[0] > dev_red[1] > dev_red[2] and dev_red[2] < 0.1, dev_red
    assert gap[0] > gap[1] > gap[2] and all(g < d for g, d in zip(gap, dev_full)), (gap, dev_full)


def test_full_slip_field_tends_to_the_reduced_one_like_a_power_of_eps():
    """The reduced loop (eqs. (24)-(25)) against the full loop at theta = 2 theta_1, fixed mu',
    L = 30, on interior contacts: the error falls like eps^p with p measured near 1
    (benchmarks/results/bench_reduced_limit.csv)."""
    kts = (0.1, 0.01, 0.001)
    errs = [slip_field_errors(scene_at(MUP, kt, L=30), fractions=(2.0,), steps_per_unit=400)[0]["err_interior"]
            for kt in kts]
    p = power_law_exponent(np.sqrt(kts), errs)
    assert errs[0] > errs[1] > errs[2] and errs[2] < 0.08, errs
    assert p > 0.6, (p, errs)


def test_on_fixed_walls_the_reduced_loop_is_the_lowest_order_and_converges_faster():
    """On walls='fixed' the reduced model's wall conditions are the full model's exact lowest order
    (linmodel.reduced.operators), so the interior error falls faster than on the paper's sliding
    walls: like eps^p with p > 1 at L = 30 (bench_reduced_limit_fixed.csv: 1.14 at f = 2), where the
    sliding walls give about 0.94. The eta-wall's prescribed contacts are no contacts of the model
    and are left out."""
    kts = (0.1, 0.01, 0.001)
    fixed = [slip_field_errors(scene_at(MUP, kt, L=30, walls="fixed"), fractions=(2.0,), steps_per_unit=400)[0]
             for kt in kts]
    errs = [r["err_interior"] for r in fixed]
    assert errs[0] > errs[1] > errs[2] and errs[2] < 0.08, errs
    assert power_law_exponent(np.sqrt(kts), errs) > 1.0, errs
    assert all(r["xi_slip_full"] == 0 for r in fixed)


def test_slip_line_field_decays_like_one_over_r_as_in_eq_29():
    """A prescribed straight slip line in the full model (no Coulomb loop): the field around its
    tip falls like 1/r' (eq. (29)), and the full model's field is the reduced solvers' (eqs. (24) and
    27) on the same triangle."""
    sc = Scene(L=100, kt=0.1, mu=0.5)
    f = slip_line_field(sc, i0=30, j_tip=30)
    p, amp, _ = field_decay(f, 2.0, 6.0)
    assert -1.15 < p < -0.85, p
    r = np.hypot(f["xi"], f["eta"])
    m = (r >= 2) & (r <= 6) & (np.abs(f["xi"]) >= 2)
    for form, tol in (("eq24", 0.1), ("eq27", 0.1)):
        g = reduced_slip_line_field(sc, 30, 30, form=form)
        E_full, E_red = np.hypot(f["Ex"], f["Ey"])[m], np.hypot(g["Ex"], g["Ey"])[m]
        rel = np.linalg.norm(E_red - E_full) / np.linalg.norm(E_full)
        assert rel < tol, (form, rel)


def test_slip_is_screened_behind_the_tip():
    """nu . E' < 0 where eq. (29) says (the half-plane eta' + mu' xi > 0, behind the tip) on most
    of the annulus, and the largest drive points ahead of the tip (downward)."""
    f = slip_line_field(Scene(L=100, kt=0.1, mu=0.5), i0=30, j_tip=30)
    s = screening(f, MUP, 2.0, 6.0)
    assert s["sign_agreement"] > 0.8, s
    assert abs(s["angle_max"]) < 90, s  # ahead of the tip


@pytest.mark.parametrize("mup", [1.0, MUP])
def test_critical_state_threshold_is_eq_33_and_smallest_at_beta_c(mup):
    """eq. (27) solved on a doubly periodic box (FFT), the critical state perturbed by a band of
    slope beta: the measured threshold is eq. (33)'s, and its minimum over beta is at beta_c with
    value 1/beta_c^2 (eq. (34))."""
    bc = beta_c(mup)
    for b in (0.3 * mup, bc, 0.8 * mup):
        assert critical_state_threshold(b, mup) == pytest.approx(float(stability_threshold(b, mup)), rel=1e-4)
    betas = np.linspace(0.05, 0.95, 91) * mup
    thr = [critical_state_threshold(b, mup, nx=128, ny=128) for b in betas]
    assert betas[int(np.argmin(thr))] == pytest.approx(bc, abs=0.011 * mup)
    assert min(thr) == pytest.approx(1 / bc**2, rel=2e-3)


def test_critical_state_grows_only_above_the_threshold():
    bc = beta_c(MUP)
    thr = float(stability_threshold(bc, MUP))
    assert critical_state_growth(bc, MUP, 0.97 * thr) == pytest.approx(1.0, abs=1e-12)
    assert critical_state_growth(bc, MUP, 1.03 * thr) > 10.0


def test_zone_measures_recover_a_known_tilt_and_drift():
    """Synthetic slip: zones along xi = x0 + beta eta' growing down from the free surface, the
    whole pattern drifting at u columns per unit theta. The measures return beta and u."""
    L, h = 80, math.sqrt(0.05) / math.sin(math.pi / 3)
    beta, u = 0.6, -0.5
    from linmodel.lattice import make_lattice

    lat = make_lattice(L)
    e = lat.is_eta
    ci, cj = lat.contact_ij()
    i, j = ci[e], cj[e]
    theta = np.arange(0, 12.001, 0.25)
    slip = np.zeros((theta.size, i.size))
    for t, th in enumerate(theta):
        depth_reach = 5 + 2 * th  # rows below the surface that are slipping
        rate = np.zeros(i.size)
        for x0 in range(5, L, 8):
            x = x0 + u * th + beta * h * j
            rate += np.exp(-0.5 * ((i - x) / 0.6) ** 2)
        rate *= (L - 1 - i - j) <= depth_reach
        slip[t] = (slip[t - 1] if t else 0) + 0.25 * rate
    out, _ = zone_measures(theta, slip, i, j, L, h)
    assert out["beta_late"] == pytest.approx(beta, abs=0.05)
    assert out["drift_late"] == pytest.approx(u, abs=0.05)


def test_reduced_result_tables_match_the_full_model_shape():
    sc = Scene(L=12, kt=0.1, mu=0.5)
    r = simulate_reduced(sc, theta_end=6, dtheta=0.01, snapshots=[6])
    contacts, sites = r.snapshot(6)
    assert list(contacts.columns[:3]) == ["i", "j", "dir"] and len(contacts) == 12 * 11 // 2
    assert {"N", "T", "psi_eta", "slipped", "tension"} <= set(contacts.columns)
    assert len(sites) == 12 * 13 // 2 and {"v_prime", "V", "phi"} <= set(sites.columns)
    assert r.onset_theta_exact < r.onset_theta <= r.onset_theta_exact + 0.01 + 1e-12
    assert (contacts["psi_eta"] > 0).sum() > 0
