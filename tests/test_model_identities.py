"""Exact identities of the linearized model (Secs. 2-3): initial state, energy, null mode,
closed-form frictionless forces, equilibrium residuals, Coulomb after every update."""
import numpy as np
import pytest
import scipy.sparse.linalg as spla
from independent_geometry import Geometry, gravity_oblique, sgn_paper

from linmodel import Scene, simulate
from linmodel.equilibrium import initial_state, linear_response, wall_reactions
from linmodel.operators import build_operators, energy, energy_gradient, null_mode

SCENES = [Scene(L=12), Scene(L=9, alpha0=75, phig=10, kt=0.3), Scene(L=8, kw=5.0), Scene(L=8, walls="fixed"),
          Scene(L=8, rotating="eta")]


@pytest.mark.parametrize("scene", SCENES, ids=lambda s: f"L{s.L}-{s.walls}-{s.rotating}-kw{s.kw}")
def test_initial_slips_cancel_the_geometric_tangential_displacement_and_state_is_equilibrium(scene):
    ops = build_operators(scene)
    st = initial_state(ops)
    # T = 0 from the disks' own motion (tests/independent_geometry.py) and eqs. (6)-(7)'s signs,
    # not from the operator that defined Psi^0
    geo = Geometry(scene.L, scene.alpha0)
    n = geo.n
    assert np.all(st.q0[2 * n :] == 0)
    _, T_geo = geo.normal_and_tangential(geo.cartesian(st.q0[:n], st.q0[n : 2 * n]), st.q0[2 * n :])
    assert np.abs(T_geo).max() > 0.1  # the frictionless packing does shear its contacts
    T = T_geo + sgn_paper(geo.is_eta) * st.Psi0
    assert np.abs(T).max() < 1e-12 * max(1.0, np.abs(st.N0).max())
    # the frictionless state solves the full (k_t > 0) equilibrium too, with Phi = 0
    q = ops.expand(spla.spsolve(ops.K, ops.rhs(0.0, st.Psi0)), 0.0)
    assert np.abs(q - st.q0).max() < 1e-9 * np.abs(st.q0).max()
    assert np.abs(ops.P.T @ energy_gradient(ops, st.q0, st.Psi0)).max() < 1e-10 * ops.lat.n_sites


def test_frictionless_forces_match_closed_form():
    """Away from the walls each line carries exactly its own weight component (Sec. 4):
    ``N_eta^0 = -g_eta (L-1-i-j)`` for i >= 1 and ``N_xi^0 = -g_xi (L-1-i-j)`` for j >= 1, with
    g_xi, g_eta the oblique components of the tilted gravity vector (not the Scene's)."""
    scene = Scene(L=15, alpha0=65, phig=-8)
    g_xi, g_eta = gravity_oblique(65.0, -8.0)
    assert g_xi > 1.2 * g_eta  # a swap of the two would show
    ops = build_operators(scene)
    st = initial_state(ops)
    ci, cj = ops.lat.contact_ij()
    depth = scene.L - 1 - ci - cj
    eta, xi = ops.lat.is_eta, ~ops.lat.is_eta
    m = eta & (ci >= 1)
    np.testing.assert_allclose(st.N0[m], -g_eta * depth[m], rtol=1e-11)
    m = xi & (cj >= 1)
    np.testing.assert_allclose(st.N0[m], -g_xi * depth[m], rtol=1e-11)
    # the wall rows are more compressed: they carry the wall-parallel load of the lines
    assert np.all(st.N0[eta & (ci == 0)] < -g_eta * depth[eta & (ci == 0)])


def test_wall_reactions_balance_weight():
    scene = Scene(L=14, phig=-15)
    ops = build_operators(scene)
    st = initial_state(ops)
    Rx, Re = wall_reactions(ops, st.N0, st.T0)
    total = Rx.sum() * np.array(scene.xi_perp) + Re.sum() * np.array(scene.eta_perp)
    np.testing.assert_allclose(total, -scene.n_sites * np.array(scene.gravity), rtol=1e-12)
    assert np.all(Rx > 0) and np.all(Re > 0)


def test_energy_gradient_matches_finite_differences():
    scene = Scene(L=6, kt=0.3, kw=2.0)
    ops = build_operators(scene)
    rng = np.random.default_rng(1)
    q = rng.standard_normal(3 * ops.lat.n_sites)
    Psi = rng.standard_normal(ops.lat.n_contacts)
    theta = 0.7
    g = energy_gradient(ops, q, Psi, theta)
    h = 1e-6
    for k in rng.choice(q.size, 12, replace=False):
        e = np.zeros_like(q)
        e[k] = h
        fd = (energy(ops, q + e, Psi, theta) - energy(ops, q - e, Psi, theta)) / (2 * h)
        assert abs(fd - g[k]) < 1e-6 * max(1.0, abs(g[k]))


def test_null_mode_costs_no_energy_and_pinning_changes_no_force():
    scene = Scene(L=10)
    ops = build_operators(scene)
    st = initial_state(ops)
    v = null_mode(ops.lat)
    rng = np.random.default_rng(2)
    q = rng.standard_normal(v.size)
    assert abs(energy(ops, q + 3.7 * v, st.Psi0) - energy(ops, q, st.Psi0)) < 1e-9 * abs(energy(ops, q, st.Psi0))
    N, T = ops.forces(v, 0 * st.Psi0)
    assert np.abs(N).max() == 0 and np.abs(T).max() < 1e-15
    # the kernel of the unpinned stiffness is exactly this one mode
    P_all = ops.P  # Phi_00 pinned: add its column back and check the singular direction
    import scipy.sparse as sp

    n = ops.lat.n_sites
    extra = sp.csc_matrix((np.ones(1), ([2 * n], [0])), shape=(3 * n, 1))
    P2 = sp.hstack([P_all, extra]).tocsc()
    Kfull = ops.BN.T @ ops.BN + scene.kt * ops.BT.T @ ops.BT
    K2 = (P2.T @ Kfull @ P2).toarray()
    ev, vec = np.linalg.eigh(K2)
    assert ev[0] < 1e-12 * ev[-1] and ev[1] > 1e-6 * ev[-1]
    # a different pin (least-norm solution of the singular system) gives the same forces
    Psi = st.Psi0 + 0.1 * rng.standard_normal(st.Psi0.size)
    b2 = -(P2.T @ (ops.G + scene.kt * ops.BT.T @ (ops.sgn * Psi)))
    x2 = np.linalg.lstsq(K2, b2, rcond=None)[0]
    Na, Ta = ops.forces(P2 @ x2, Psi)
    Nb, Tb = ops.forces(ops.expand(spla.spsolve(ops.K, ops.rhs(0.0, Psi)), 0.0), Psi)
    assert np.abs(Na - Nb).max() < 1e-8 * np.abs(Nb).max()
    assert np.abs(Ta - Tb).max() < 1e-8 * np.abs(Nb).max()


@pytest.mark.parametrize("method", ["direct", "fast", "graded"])
def test_equilibrium_residual_and_coulomb_at_every_snapshot(method):
    scene = Scene(L=20)
    res = simulate(scene, theta_end=8, dtheta=2e-3, snapshots=[1, 3, 5, 8], method=method)
    ops = res.ops
    assert res.summary["max_equilibrium_residual"] < 1e-9
    assert res.summary["max_coulomb_violation"] == 0.0
    for th in (1, 3, 5, 8):
        s = res.state(th)
        g = ops.P.T @ energy_gradient(ops, s.q, s.Psi_eq, s.theta)
        scale = np.abs(ops.P.T @ ops.G).max() + np.abs(ops.K @ (ops.P.T @ s.q)).max()
        assert np.abs(g).max() < 1e-9 * scale
        # Coulomb (eq. (14)) holds after the update in the state itself (q and the new Psi), with
        # equality where it slipped (every step, from geometry: test_coulomb.py)
        N, T = ops.forces(s.q, s.Psi)
        lim = np.maximum(-scene.mu * N, 0) / scene.kt
        assert np.all(np.abs(T) <= lim * (1 + 1e-12) + 1e-12)
        assert s.slipped.any() or th < res.onset_theta_exact
        np.testing.assert_allclose(np.abs(T[s.slipped]), lim[s.slipped], rtol=1e-11)


def test_linear_response_before_onset():
    scene = Scene(L=16)
    res = simulate(scene, theta_end=3, dtheta=1e-3, snapshots=[0.5, 1.0, 2.0], method="direct",
                   skip_to_onset=False)
    ops = res.ops
    st = initial_state(ops)
    from linmodel.solver import LinearSolver

    q1 = linear_response(ops, LinearSolver(ops.K).solve)
    for th in (0.5, 1.0, 2.0):
        s = res.state(th)
        assert th < res.onset_theta_exact
        np.testing.assert_allclose(s.q, st.q0 + th * q1, atol=1e-10 * np.abs(st.q0).max())
        assert not s.slipped.any()


@pytest.mark.parametrize("scene", [Scene(L=20), Scene(L=13, mu=0.2, alpha0=70, phig=5)],
                         ids=["paper-L20", "other"])
def test_stepped_onset_within_one_dtheta_above_exact(scene):
    for dtheta in (1e-2, 3e-3, 1e-3):
        res = simulate(scene, theta_end=6, dtheta=dtheta, method="direct", skip_to_onset=False)
        assert res.onset_theta_exact < res.onset_theta <= res.onset_theta_exact + dtheta + 1e-12


def test_skipping_to_onset_changes_nothing():
    scene = Scene(L=14)
    a = simulate(scene, theta_end=5, dtheta=2e-3, snapshots=[5], method="direct", skip_to_onset=False)
    b = simulate(scene, theta_end=5, dtheta=2e-3, snapshots=[5], method="direct")
    assert a.onset_theta == b.onset_theta
    assert np.abs(a.state(5).Psi - b.state(5).Psi).max() < 1e-10 * np.abs(a.state(5).Psi - a.Psi0).max()
    assert b.summary["solves"] < a.summary["solves"]


def test_friction_that_never_breaks_costs_one_solve():
    res = simulate(Scene(L=12, mu=50.0), theta_end=2, dtheta=1e-3, snapshots=[1, 2])
    assert res.onset_theta is None and res.onset_theta_exact > 2
    assert res.summary["solves"] == 1
    assert not res.state(2).slipped.any()
