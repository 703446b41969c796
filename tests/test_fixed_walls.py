"""Fixed walls (``walls='fixed'``): a wall particle's translation follows the wall, its rotation
is free, and a contact between two particles of the same wall carries no force (its normal
spring is prescribed at N = 0, so its Coulomb limit is 0). Checked against explicit geometry,
eqs. (6)-(7) written out here, and the paper's loop applied literally to those contacts."""
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from linmodel import Scene, simulate
from linmodel.lattice import make_lattice
from linmodel.operators import build_operators, contact_operators, gravity_vector


def _same_wall(lat):
    """Contacts whose two particles touch the same wall: row j = 0 or column i = 0."""
    i1, j1, i2, j2 = lat.i[lat.c1], lat.j[lat.c1], lat.i[lat.c2], lat.j[lat.c2]
    return ((j1 == 0) & (j2 == 0)) | ((i1 == 0) & (i2 == 0))


def test_prescribed_contacts_are_the_wall_rows_and_the_stiffness_is_regular():
    for L in (3, 7, 12):
        ops = build_operators(Scene(L=L, walls="fixed"))
        assert np.array_equal(ops.prescribed, _same_wall(ops.lat)) and ops.prescribed.sum() == 2 * (L - 1)
        # pins exactly the three corner rotations and the null mode: the reduced stiffness is regular
        ev = np.linalg.eigvalsh(ops.K.toarray())
        assert ev[0] > 1e-8 * ev[-1]
        assert ops.P.shape[1] == 2 * (L - 1) * (L - 2) // 2 + ops.lat.n_sites - 4
    for sc in (Scene(L=7), Scene(L=7, kw=3.0), Scene(L=7, rotating="eta")):
        assert not build_operators(sc).prescribed.any()


def test_wall_particles_move_with_the_wall_and_wall_rows_carry_nothing():
    """xi-wall particle (i, 0) moves by (0, -theta i) (Cartesian: the wall point it touches),
    eta-wall particles stay; N, T and the slip of the wall-row contacts stay 0."""
    scene = Scene(L=14, walls="fixed")
    res = simulate(scene, theta_end=6, dtheta=2e-3, snapshots=[1, 6], method="direct")
    lat = res.ops.lat
    s, c = np.sin(scene.a0), np.cos(scene.a0)
    for th in (1, 6):
        contacts, sites = res.snapshot(th, stress=False)
        U, V = sites["U"].to_numpy(), sites["V"].to_numpy()
        # eq. (1): disp = (U eta_perp + V xi_perp) / sin a0
        disp = (np.outer(U, [s, -c]) + np.outer(V, [0.0, 1.0])) / s
        xw, ew = lat.j == 0, lat.i == 0
        np.testing.assert_allclose(disp[xw], np.column_stack([0 * lat.i[xw], -th * lat.i[xw]]), atol=1e-12)
        np.testing.assert_allclose(disp[ew], 0.0, atol=1e-12)
        pres = contacts["prescribed"].to_numpy()
        assert np.array_equal(pres, _same_wall(lat))
        assert np.all(contacts["N"][pres] == 0) and np.all(contacts["T"][pres] == 0)
        assert np.all(contacts["Psi"][pres] == contacts["Psi0"][pres]) and not contacts["slipped"][pres].any()
    assert (res.state(6).Psi != res.Psi0)[~res.ops.prescribed].any()
    h = res.history
    assert h["max_ratio"].max() <= 1 + 1e-9 and h["n_tension"].iloc[0] == 0


def test_onset_with_fixed_walls_is_positive_and_at_the_free_surface():
    scene = Scene(L=20, walls="fixed")
    res = simulate(scene, theta_end=4, dtheta=1e-3, method="direct", skip_to_onset=False)
    on = res.summary["onset_contact"]
    assert 1.0 < res.onset_theta_exact < res.onset_theta <= res.onset_theta_exact + 1e-3 + 1e-12
    assert on["dir"] == "eta" and on["depth"] <= 1
    # later than with sliding walls: the wall rows no longer share out the wall-parallel load
    assert res.onset_theta_exact > simulate(Scene(L=20), theta_end=0).onset_theta_exact


def test_coulomb_holds_on_every_loadable_contact_from_the_state():
    """T recomputed from U, V, Phi and Psi by eqs. (6)-(7) (written out here), then eq. (14) on every
    contact the equilibrium can load, with equality where it slipped in the last step."""
    scene = Scene(L=16, walls="fixed", alpha0=62, phig=-12)
    res = simulate(scene, theta_end=7, dtheta=1e-3, snapshots=[7])
    contacts, sites = res.snapshot(7, stress=False)
    lat = res.ops.lat
    s, c = np.sin(scene.a0), np.cos(scene.a0)
    U, V, Phi = (sites[k].to_numpy() for k in ("U", "V", "Phi"))
    a, b = lat.c1, lat.c2
    eta = lat.is_eta
    dU, dV, sPhi = U[b] - U[a], V[b] - V[a], Phi[a] + Phi[b]
    Psi = contacts["Psi"].to_numpy()
    T = np.where(eta, (dU - c * dV) / s + sPhi / 2 + Psi, (dV - c * dU) / s - sPhi / 2 - Psi)
    N = np.where(eta, dV, dU)
    m = ~contacts["prescribed"].to_numpy()
    scale = np.abs(N).max()
    np.testing.assert_allclose(T[m], contacts["T"][m], atol=1e-10 * scale)
    np.testing.assert_allclose(N, contacts["N"], atol=1e-10 * scale)
    lim = np.maximum(-scene.mu * N, 0) / scene.kt
    assert np.all(np.abs(T[m]) <= lim[m] * (1 + 1e-9) + 1e-10 * scale)
    sl = contacts["slipped"].to_numpy()
    assert sl.sum() > 0
    np.testing.assert_allclose(np.abs(T[sl]), lim[sl], rtol=1e-8)


def _paper_loop_with_wall_row_friction(scene, dtheta, theta_end):
    """The paper's loop taken literally with fixed walls: every contact keeps its tangential
    spring and gets eq. (14)'s check, the wall rows included (their Coulomb limit is 0, so they
    are reset to T = 0 each step). The fixed-wall constraint is built here by hand: only
    interior particles translate, every rotation but Phi_00 is free, xi-wall particle (i, 0)
    has V = -sin(a0) theta i."""
    lat = make_lattice(scene.L)
    n = lat.n_sites
    BN, BT, sgn = contact_operators(lat, scene.a0)
    G = gravity_vector(lat, scene)
    inner = np.flatnonzero((lat.i >= 1) & (lat.j >= 1))
    cols = np.r_[inner, inner + n, 2 * n + np.arange(1, n)]
    P = sp.csc_matrix((np.ones(cols.size), (cols, np.arange(cols.size))), shape=(3 * n, cols.size))
    w = np.zeros(3 * n)
    xw = np.flatnonzero(lat.j == 0)
    w[n + xw] = -np.sin(scene.a0) * lat.i[xw]
    Kf = (BN.T @ BN + scene.kt * BT.T @ BT).tocsc()
    lu = spla.splu((P.T @ Kf @ P).tocsc())
    Pt = P[:, : 2 * inner.size]
    q0 = Pt @ spla.spsolve((Pt.T @ BN.T @ BN @ Pt).tocsc(), -(Pt.T @ G))
    Psi0 = -sgn * (BT @ q0)
    Psi = Psi0.copy()
    for k in range(int(round(theta_end / dtheta)) + 1):
        th = k * dtheta
        q = P @ lu.solve(-(P.T @ (G + th * (Kf @ w) + scene.kt * (BT.T @ (sgn * Psi))))) + th * w
        N, T = BN @ q, BT @ q + sgn * Psi
        lim = np.maximum(-scene.mu * N, 0) / scene.kt
        Tn = np.where(np.abs(T) > lim, np.copysign(lim, T), T)
        Psi = Psi + sgn * (Tn - T)
    return N, Tn, Psi - Psi0


def test_paper_loop_with_friction_on_the_wall_rows_converges_to_the_model():
    """Why the wall rows are no contacts of the model: the literal loop differs from it by
    O(dtheta) on every loadable contact (at L = 10, theta = 4, largest difference in T over the
    largest |N|: 4.0e-3, 2.0e-3, 9.9e-4 at dtheta 4e-3, 2e-3, 1e-3), i.e. the model is that
    loop's dtheta -> 0 limit."""
    scene = Scene(L=10, walls="fixed")
    errs = []
    for dt in (4e-3, 2e-3):
        N, T, dPsi = _paper_loop_with_wall_row_friction(scene, dt, 4.0)
        r = simulate(scene, theta_end=4, dtheta=dt, snapshots=[4], method="direct")
        s, m = r.state(4), r.ops.loadable
        assert (s.Psi - r.Psi0)[m].any()
        scale = np.abs(s.N).max()
        errs.append(max(np.abs(N - s.N)[m].max(), np.abs(T - s.T)[m].max()) / scale)
    assert errs[1] < 5e-3 and 1.6 < errs[0] / errs[1] < 2.5, errs


def test_scene_refuses_fixed_walls_without_an_inner_particle():
    from linmodel.scene import SceneError

    with pytest.raises(SceneError, match="fixed"):
        Scene(L=2, walls="fixed")
