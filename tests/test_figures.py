"""Fig. 3(b)'s arrays: the deformation with the initial state and a fitted uniform shear taken off
(the paper's recipe), or the deformation the slips made (no-slip response taken off, panel
(b')), magnified to a visible size, with the rotations as colour; the shear zones as kinks."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.collections import PatchCollection  # noqa: E402

from linmodel import Scene, simulate  # noqa: E402
from linmodel.figures import deformation_field, fig_deformation  # noqa: E402


@pytest.fixture(scope="module")
def run30():
    return simulate(Scene(L=30), theta_end=10, dtheta=1e-3, snapshots=[2, 10])


def test_nothing_is_left_before_the_first_slip(run30):
    assert 2 < run30.onset_theta_exact
    f = deformation_field(run30, 2, subtract="no-slip")
    assert max(np.abs(f["u"]).max(), np.abs(f["v"]).max(), np.abs(f["phi"]).max()) < 1e-9 * np.abs(run30.state(2).q).max()


def test_the_paper_recipe_takes_off_the_uniform_shear(run30):
    """Before the first slip the state is q^0 + theta q^1: what the recipe leaves is theta times
    q^1 minus its own affine fit, and the fitted rotation is the shear's -theta/2."""
    from linmodel.equilibrium import linear_response
    from linmodel.solver import LinearSolver

    ops, n = run30.ops, run30.ops.lat.n_sites
    f2 = deformation_field(run30, 2)
    q1 = linear_response(ops, LinearSolver(ops.K).solve)
    i, j = ops.lat.i, ops.lat.j
    X = np.column_stack([np.ones(n), i, j])
    for comp, shown in ((q1[:n], f2["u"]), (q1[n : 2 * n], f2["v"])):
        left = 2 * (comp - X @ np.linalg.lstsq(X, comp, rcond=None)[0])
        np.testing.assert_allclose(shown, left, atol=1e-9 * np.abs(comp).max())
    assert f2["phi_fit"] == pytest.approx(-1.0, abs=0.02)
    assert f2["phi"].mean() == pytest.approx(0.0, abs=0.05)  # the fit took the mean rotation off


def test_the_lattice_kinks_where_eta_contacts_slipped(run30):
    """eq. (7) on the displayed field: its tangential jump across each eta contact is minus that
    contact's slip, up to the change of the (bounded) tangential force."""
    sc, lat = run30.scene, run30.ops.lat
    f = deformation_field(run30, 10, subtract="no-slip")
    u, v, phi = f["u"], f["v"], f["phi"]
    a, b, e = lat.c1[lat.is_eta], lat.c2[lat.is_eta], lat.is_eta
    jump = (u[b] - u[a] - np.cos(sc.a0) * (v[b] - v[a])) / np.sin(sc.a0) + (phi[a] + phi[b]) / 2
    dpsi = (run30.state(10).Psi - run30.Psi0)[e]
    assert np.abs(dpsi).max() > 1.0
    assert np.corrcoef(jump, -dpsi)[0, 1] > 0.95


def test_magnified_to_a_visible_size_with_no_stray_marks(run30):
    lat = run30.ops.lat
    for sc in (None, Scene(L=30, walls="fixed")):
        res = run30 if sc is None else simulate(sc, theta_end=10, dtheta=1e-3, snapshots=[10])
        f = deformation_field(res, 10, fill=1.5)
        shift = np.hypot(f["X"] - lat.i, f["Y"] - lat.j)
        assert np.percentile(shift, 99) == pytest.approx(1.5, rel=1e-9)
        assert shift.max() < 4.0  # every disk stays next to its lattice site
        assert f["phi"].min() < 0 < f["phi"].max() and 0 < f["phi_lim"] <= np.abs(f["phi"]).max()
        fig, ax = plt.subplots()
        fig_deformation(ax, res, 10)
        (disks,) = [c for c in ax.collections if isinstance(c, PatchCollection)]
        np.testing.assert_array_equal(disks.get_array(), f["phi"])
        assert disks.get_clim() == (-f["phi_lim"], f["phi_lim"])
        x0, x1 = ax.get_xlim()
        y0, y1 = ax.get_ylim()
        assert x0 < f["X"].min() - 0.3 and f["X"].max() + 0.3 < x1 and y0 < f["Y"].min() - 0.3 and f["Y"].max() + 0.3 < y1
        assert len(fig.axes) == 2  # the colorbar
        plt.close(fig)
