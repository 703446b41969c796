"""Physics of the loop: mirror symmetry, where slip happens, convergence in dtheta, the fast
stepper against the direct one, the elastic-wall limit and the reduced equations of Sec. 4."""
import numpy as np
import pytest

from linmodel import Scene, simulate
from linmodel.reduced import beta_c, stability_threshold


def _mirror_contacts(lat):
    """Contact index map under (i, j) -> (j, i): xi contacts become eta contacts."""
    ci, cj = lat.contact_ij()
    m = np.empty(lat.n_contacts, dtype=int)
    for c in range(lat.n_contacts):
        m[c] = lat.contact_id(int(cj[c]), int(ci[c]), "xi" if lat.is_eta[c] else "eta")
    return m


@pytest.mark.parametrize("walls", ["sliding", "fixed"])
def test_mirror_symmetry(walls):
    """The scene mirrored about the bisector (other wall turning, phi_g negated) gives the
    mirrored fields: N and T map onto the mirror contact, Psi_xi -> -Psi_eta, Phi -> -Phi.
    With fixed walls the wall rows map onto each other and stay unloaded."""
    a = Scene(L=14, phig=-15, walls=walls)
    b = a.mirrored()
    ra = simulate(a, theta_end=4, dtheta=2e-3, snapshots=[4], method="direct")
    rb = simulate(b, theta_end=4, dtheta=2e-3, snapshots=[4], method="direct")
    assert ra.onset_theta_exact == pytest.approx(rb.onset_theta_exact, rel=1e-12)
    sa, sb = ra.state(4), rb.state(4)
    m = _mirror_contacts(ra.ops.lat)
    scale = np.abs(sa.N).max()
    assert np.abs(sa.N - sb.N[m]).max() < 1e-9 * scale
    assert np.abs(sa.T - sb.T[m]).max() < 1e-9 * scale
    assert np.abs((sa.Psi - ra.Psi0) + (sb.Psi - rb.Psi0)[m]).max() < 1e-9 * max(1, np.abs(sa.Psi - ra.Psi0).max())
    assert sa.slipped.sum() > 0 and np.array_equal(sa.slipped, sb.slipped[m])
    lat = ra.ops.lat
    site_m = lat.index[lat.j, lat.i]
    _, sites_a = ra.snapshot(4, stress=False)
    _, sites_b = rb.snapshot(4, stress=False)
    np.testing.assert_allclose(sites_a["Phi"].to_numpy(), -sites_b["Phi"].to_numpy()[site_m], atol=1e-9 * scale)
    np.testing.assert_allclose(sites_a["U"].to_numpy(), sites_b["V"].to_numpy()[site_m], atol=1e-9 * scale)
    assert np.array_equal(ra.ops.prescribed, rb.ops.prescribed[m])


def test_paper_parameters_slip_only_on_eta_contacts_starting_at_free_surface():
    scene = Scene(L=30)
    res = simulate(scene, theta_end=10, dtheta=1e-3, snapshots=[10])
    s = res.state(10)
    lat = res.ops.lat
    dpsi = s.Psi - res.Psi0
    assert np.abs(dpsi[~lat.is_eta]).max() == 0.0  # Psi_xi unchanged (Sec. 3)
    assert np.abs(dpsi[lat.is_eta]).sum() > 0
    assert res.summary["onset_contact"]["dir"] == "eta"
    assert res.summary["onset_contact"]["depth"] <= 1


def _slip_field(res, th):
    s = res.state(th)
    e = res.ops.lat.is_eta
    return (s.Psi - res.Psi0)[e]


def test_slip_field_converges_at_first_order_in_dtheta():
    """L = 30 is deterministic up to about theta = 6: errors against a fine reference halve
    with dtheta (first order)."""
    scene = Scene(L=30)
    th = 5.0
    ref = _slip_field(simulate(scene, theta_end=th, dtheta=1.25e-4, snapshots=[th]), th)
    errs = []
    for dt in (4e-3, 2e-3, 1e-3):
        f = _slip_field(simulate(scene, theta_end=th, dtheta=dt, snapshots=[th]), th)
        errs.append(np.linalg.norm(f - ref) / np.linalg.norm(ref))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert errs[-1] < 0.05
    assert np.all((orders > 0.7) & (orders < 1.5)), (errs, orders)


def test_fast_stepper_equals_direct_loop_in_deterministic_window():
    scene = Scene(L=30)
    kw = dict(theta_end=6, dtheta=5e-4, snapshots=[3, 4.5, 6])
    a = simulate(scene, method="direct", **kw)
    b = simulate(scene, method="fast", **kw)
    assert a.onset_theta == b.onset_theta
    for th in (3, 4.5, 6):
        fa, fb = _slip_field(a, th), _slip_field(b, th)
        assert np.linalg.norm(fa - fb) / np.linalg.norm(fa) < 1e-8
        assert np.array_equal(a.state(th).slipped, b.state(th).slipped)
    assert b.summary["solves"] < a.summary["solves"] / 5


def test_round_off_perturbations_leave_early_field_alone():
    scene = Scene(L=30)
    a = simulate(scene, theta_end=5, dtheta=1e-3, snapshots=[5])
    b = simulate(scene, theta_end=5, dtheta=1e-3, snapshots=[5], psi0_perturbation=1e-12, seed=3)
    fa, fb = _slip_field(a, 5), _slip_field(b, 5)
    assert np.linalg.norm(fa - fb) / np.linalg.norm(fa) < 1e-7


def test_elastic_walls_approach_rigid_walls():
    rigid = simulate(Scene(L=20), theta_end=0, dtheta=1e-3).onset_theta_exact
    on = [simulate(Scene(L=20, kw=kw), theta_end=0, dtheta=1e-3).onset_theta_exact for kw in (1.0, 10.0, 100.0)]
    err = np.abs(np.array(on) / rigid - 1)
    assert err[2] < 1e-3 and err[0] > err[1] > err[2]
    assert on[0] > rigid  # soft walls delay the onset (conventions note: about 2% at k_w = k_n)


def test_beta_c_minimizes_the_stability_threshold():
    for mup in (0.3, 1.0, 2.236, 5.0):
        b = np.linspace(1e-4, mup - 1e-4, 200001)
        thr = stability_threshold(b, mup)
        assert b[np.argmin(thr)] == pytest.approx(beta_c(mup), abs=1e-3)
        assert thr.min() == pytest.approx(1 / beta_c(mup) ** 2, rel=1e-6)


def test_paper_loop_forgets_how_it_was_stepped_within_a_tenth_in_theta():
    """The finding behind the graded loop (L = 30, deterministic window): steps of 4e-3 up to
    theta = 4.9 and of 1.25e-4 after it end in the very state of fine steps all the way (measured
    1.2e-12), while coarse steps all the way are off by 4.6e-3."""
    from linmodel.graded import loop_on_grid

    scene = Scene(L=30)
    fine = simulate(scene, theta_end=5, dtheta=1.25e-4, snapshots=[5])
    on = fine.onset_theta_exact
    f_ref = _slip_field(fine, 5)
    errs = {}
    for name, grid in (("switch at 4.9", np.r_[np.arange(on, 4.9, 4e-3), np.arange(4.9, 5.0, 1.25e-4), 5.0]),
                       ("coarse", np.r_[np.arange(on, 5.0, 4e-3), 5.0])):
        ops, Psi0, Psi = loop_on_grid(scene, grid)
        errs[name] = np.linalg.norm((Psi - Psi0)[ops.lat.is_eta] - f_ref) / np.linalg.norm(f_ref)
    assert errs["switch at 4.9"] < 1e-9 and errs["coarse"] > 1e-3, errs
