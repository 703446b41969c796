"""What the corner checkerboard of Fig. 3(b) is (docs/figures.md): the gear (alternating) rotation
of the no-slip elastic state, present with sliding and with fixed walls, untouched by how the
null mode is fixed, relaxed by the slips; the old panel showed minus it, the paper's recipe
leaves it out."""
import numpy as np
import pytest
import scipy.sparse.linalg as spla

from linmodel import Scene, simulate
from linmodel.equilibrium import linear_response
from linmodel.figures import deformation_field
from linmodel.gear import corner_contrast, full_stiffness, gear_amplitude, repinned, stagger
from linmodel.operators import build_operators, energy
from linmodel.solver import LinearSolver


def test_a_gear_costs_only_the_steps_of_its_amplitude():
    """By hand from eqs. (6)-(7): with the centres held, a contact's T is -+(Phi_1 + Phi_2)/2; for
    Phi = (-1)^(i+j) A that is -+(A_1 - A_2)/2, so E = k_t/2 sum (A_1 - A_2)^2/4: nothing for
    a constant A (the null mode), k_t/8 per contact and unit step for a varying one."""
    sc = Scene(L=5, kt=0.1)
    ops = build_operators(sc)
    lat, n = ops.lat, ops.lat.n_sites
    A = np.random.default_rng(3).standard_normal(n)
    for amp in (np.full(n, 0.7), A):
        q = np.zeros(3 * n)
        q[2 * n :] = (-1.0) ** (lat.i + lat.j) * amp
        hand = 0.5 * sc.kt * sum((amp[a] - amp[b]) ** 2 / 4 for a, b in zip(lat.c1, lat.c2))
        assert energy(ops, q, np.zeros(lat.n_contacts)) == pytest.approx(hand, rel=1e-12, abs=1e-15)


def test_the_gear_amplitude_reads_a_checkerboard_and_shifts_with_the_null_mode():
    ops = build_operators(Scene(L=20))
    lat = ops.lat
    smooth = 0.3 + 0.05 * lat.i - 0.02 * lat.j
    A = gear_amplitude(ops, smooth + 1.5 * stagger(lat))
    inner = (lat.i >= 1) & (lat.j >= 1) & (lat.i + lat.j <= lat.L - 2)  # four neighbours
    np.testing.assert_allclose(A[inner], 1.5, atol=1e-12)
    np.testing.assert_allclose(gear_amplitude(ops, smooth + 2.5 * stagger(lat)) - A, 1.0, atol=1e-12)


@pytest.fixture(scope="module")
def runs():
    return {w: simulate(Scene(L=30, walls=w), theta_end=20, dtheta=1e-3, snapshots=[10, 20])
            for w in ("sliding", "fixed")}


def no_slip(res):
    ops = res.ops
    return linear_response(ops, LinearSolver(ops.K).solve)


def test_the_null_mode_fix_does_not_make_it(runs):
    """Pinning Phi at a bulk site instead of the solver's leaves every translation and the
    corner contrast unchanged; Phi moves by one uniform checkerboard."""
    ops = runs["sliding"].ops
    lat, n = ops.lat, ops.lat.n_sites
    q1 = no_slip(runs["sliding"])
    P, K = repinned(ops, int(lat.index[8, 9]))
    q1b = P @ spla.splu(K).solve(-(P.T @ (full_stiffness(ops) @ ops.w))) + ops.w
    np.testing.assert_allclose(q1b[: 2 * n], q1[: 2 * n], atol=1e-9 * np.abs(q1).max())
    d = (q1b - q1)[2 * n :] * stagger(lat)
    np.testing.assert_allclose(d, d[0], atol=1e-9)
    assert abs(d[0]) > 0.1  # the two pins do pick different members of the null family
    a, b = corner_contrast(ops, q1[2 * n :]), corner_contrast(ops, q1b[2 * n :])
    for key in ("corner_xi", "corner_eta"):
        assert b[key] == pytest.approx(a[key], abs=1e-9)


def test_it_is_the_no_slip_state_s_gear_which_the_slips_relax(runs):
    n = runs["sliding"].ops.lat.n_sites
    c = {}
    for walls, res in runs.items():
        c[walls] = corner_contrast(res.ops, no_slip(res)[2 * n :])
        # the no-slip state already has it: larger than the shear's own rotation, opposite at the two corners
        assert c[walls]["corner_xi"] > 1.3 * c[walls]["bulk_smooth_rms"]
        assert c[walls]["corner_eta"] == pytest.approx(-c[walls]["corner_xi"], rel=0.1)
    # not a mode the sliding walls allow: fixed walls give it within 25%
    assert c["fixed"]["corner_xi"] == pytest.approx(c["sliding"]["corner_xi"], rel=0.25)
    res = runs["sliding"]
    ops, q1 = res.ops, no_slip(res)
    for th in (10, 20):
        phi = res.state(th).q[2 * n :]
        gear = th * c["sliding"]["corner_xi"]
        own = corner_contrast(ops, phi)
        old = corner_contrast(ops, phi - th * q1[2 * n :])
        assert abs(own["corner_xi"]) < 0.2 * gear and abs(own["corner_eta"]) < 0.25 * gear  # relaxed
        assert -old["corner_xi"] == pytest.approx(gear, rel=0.2)  # the old figure: minus the no-slip gear
        assert old["corner_eta"] == pytest.approx(gear, rel=0.2)


def test_the_paper_recipe_leaves_the_corners_to_the_zones(runs):
    """At theta = 20 the corners' checkerboard is a few percent of panel (b)'s colour range and
    a large part of panel (b')'s."""
    res = runs["sliding"]
    b, b_ = deformation_field(res, 20), deformation_field(res, 20, subtract="no-slip")
    cb, cb_ = corner_contrast(res.ops, b["phi"]), corner_contrast(res.ops, b_["phi"])
    assert max(abs(cb["corner_xi"]), abs(cb["corner_eta"])) < 0.1 * b["phi_lim"]
    assert min(abs(cb_["corner_xi"]), abs(cb_["corner_eta"])) > 0.3 * b_["phi_lim"]


def test_the_figure_states_its_magnifications_and_has_no_layout_defect(runs):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from linmodel.figcheck import layout_problems
    from linmodel.figures import fig3b

    fig, (b, b_) = fig3b(runs["sliding"], 20)
    try:
        assert layout_problems(fig, dpi=150) == []
        caption = " ".join(t.get_text() for t in fig.texts)
        assert f"{b['scale']:.3g}" in caption and f"{b_['scale']:.3g}" in caption
        assert "counter-clockwise darker" in caption
        assert [ax.get_title().split(" ")[0] for ax in fig.axes[:2]] == ["(b)", "(b')"]
    finally:
        plt.close(fig)
