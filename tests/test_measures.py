"""comparisons.measures on hand-made slip fields whose right answers are worked out here: set
overlap, slip totals and shares, depth, and the angles of straight zones in the oblique lattice."""
import numpy as np
import pytest
from independent_geometry import Geometry, gravity_oblique

from comparisons import measures as M
from linmodel import Scene
from linmodel.lattice import make_lattice


def test_jaccard_is_intersection_over_union():
    a = np.zeros(10, bool)
    b = np.zeros(10, bool)
    a[:3], b[:6] = True, True  # a inside b: 3 / 6, not 3 / min(3, 6) = 1
    assert M.jaccard(a, b) == pytest.approx(0.5)
    assert M.jaccard(b, a) == pytest.approx(0.5)
    c = np.zeros(10, bool)
    c[4:8] = True  # b and c share 2 of 8
    assert M.jaccard(b, c) == pytest.approx(2 / 8)
    assert M.jaccard(a, c) == 0.0
    assert M.jaccard(a, np.zeros(10, bool)) == 0.0
    assert M.jaccard(np.zeros(10, bool), np.zeros(10, bool)) == 1.0


def test_slipped_set_threshold_is_five_percent_of_mu_g_eta_over_kt():
    scene = Scene(L=5, mu=0.4, kt=0.2, alpha0=70.0, phig=-12.0)
    _, g_eta = gravity_oblique(70.0, -12.0)
    thr = 0.05 * 0.4 * g_eta / 0.2
    dpsi = np.array([0.0, 0.99 * thr, -0.99 * thr, 1.01 * thr, -1.01 * thr, 50.0])
    np.testing.assert_array_equal(M.slipped_set(dpsi, scene), [False, False, False, True, True, True])


def test_total_slip_eta_share_depth_and_exceptions_on_a_hand_made_field():
    L = 6
    lat = make_lattice(L)
    dpsi = np.zeros(lat.n_contacts)
    e = {k: lat.contact_id(*k, "eta") for k in [(0, 4), (2, 1), (1, 1)]}
    x = {k: lat.contact_id(*k, "xi") for k in [(3, 0), (0, 0)]}
    dpsi[e[(0, 4)]], dpsi[e[(2, 1)]], dpsi[e[(1, 1)]] = 1.5, -2.0, 0.5
    dpsi[x[(3, 0)]], dpsi[x[(0, 0)]] = -1.0, 0.0
    assert M.total_slip(dpsi) == pytest.approx(5.0)
    assert M.eta_share(lat, dpsi) == pytest.approx(4.0 / 5.0)
    assert M.eta_share(lat, np.zeros(lat.n_contacts)) == 1.0
    # over the slipped set of a scene: contacts below its threshold (SLIPPED_REL of
    # mu g_eta / k_t, computed here from the scene) leave the sums
    sc = Scene(L=L, mu=0.5, kt=0.1)
    thr = M.SLIPPED_REL * sc.mu * sc.g_eta / sc.kt
    small = np.where(np.abs(dpsi) > 0, np.sign(dpsi) * 0.5 * thr, 0.0)
    small[e[(2, 1)]] = -2.0  # the one contact above the threshold
    assert M.total_slip(small, sc) == pytest.approx(2.0) and M.total_slip(small) > 2.0
    assert M.eta_share(lat, small, sc) == 1.0 and M.eta_share(lat, small) < 1.0
    # depths L - 1 - i - j: (0,4) -> 1, (2,1) -> 2, (1,1) -> 3, (3,0) -> 2
    mask = dpsi != 0
    assert M.zone_depth(lat, mask) == 3
    mask[e[(1, 1)]] = False
    assert M.zone_depth(lat, mask) == 2
    assert M.zone_depth(lat, np.zeros(lat.n_contacts, bool)) == -1
    other = mask.copy()
    other[x[(3, 0)]] = False
    other[x[(0, 0)]] = True
    assert sorted(M.set_exceptions(lat, mask, other)) == [(0, 0, "xi", "b"), (3, 0, "xi", "a")]


def _line_angle_to_eta(geo, step):
    """Angle (0-90 degrees) between eta and the lattice line of step (di, dj) in the real plane."""
    v = step[0] * geo.xi + step[1] * geo.eta
    return float(np.degrees(np.arccos(abs(v @ geo.eta) / np.linalg.norm(v))))


ALPHA0 = 70.0
# lattice lines of eta contacts (lower sites), their step, and the angle to eta in closed form
ZONES = [
    ("eta-column", [(6, j) for j in range(2, 14)], (0, 1), 0.0),
    ("xi-row", [(i, 5) for i in range(2, 14)], (1, 0), ALPHA0),
    ("free-surface", [(i, 20 - i) for i in range(6, 16)], (1, -1), 90.0 - ALPHA0 / 2),
    ("diagonal", [(i, i - 1) for i in range(3, 11)], (1, 1), ALPHA0 / 2),
]


@pytest.mark.parametrize("name,sites,step,angle", ZONES, ids=[z[0] for z in ZONES])
def test_zone_angle_of_a_straight_zone_in_the_oblique_lattice(name, sites, step, angle):
    L = 24
    lat, geo = make_lattice(L), Geometry(L, ALPHA0)
    assert _line_angle_to_eta(geo, step) == pytest.approx(angle, abs=1e-9)
    inc = np.zeros(lat.n_contacts)
    for k, ij in enumerate(sites):
        inc[lat.contact_id(*ij, "eta")] = 1.0 + 0.01 * (k % 2)  # uneven weights on a straight line
    clusters, mean = M.zone_orientation(lat, np.radians(ALPHA0), inc)
    assert len(clusters) == 1 and clusters[0]["size"] == len(sites)
    assert mean == pytest.approx(angle, abs=1e-6)
    assert clusters[0]["depth"] == max(L - 1 - i - j for i, j in sites)
    # the sign of the increment does not matter (slip either way is slip)
    assert M.zone_orientation(lat, np.radians(ALPHA0), -inc)[1] == pytest.approx(angle, abs=1e-6)


def test_zone_angles_are_averaged_with_the_increment_as_weight():
    L = 24
    lat = make_lattice(L)
    inc = np.zeros(lat.n_contacts)
    for j in range(2, 12):  # 10 contacts of weight 3 along eta (0 degrees)
        inc[lat.contact_id(3, j, "eta")] = 3.0
    for i in range(8, 14):  # 6 contacts of weight 1 along xi (alpha0), far from the first zone
        inc[lat.contact_id(i, 2, "eta")] = 1.0
    clusters, mean = M.zone_orientation(lat, np.radians(ALPHA0), inc)
    assert sorted(c["size"] for c in clusters) == [6, 10]
    assert mean == pytest.approx((30 * 0.0 + 6 * ALPHA0) / 36, abs=1e-6)
