"""The model's linear operators against the explicit geometry of disks, walls and gravity
(tests/independent_geometry.py): contact kinematics (eqs. (2), (5)-(7)) on every contact direction,
the rigid and elastic wall constraints, and the oblique gravity components (eq. (9))."""
import numpy as np
import pytest
from independent_geometry import Geometry, gravity_cartesian, gravity_oblique, rot90, sgn_paper

from linmodel import Scene
from linmodel.lattice import make_lattice
from linmodel.operators import build_operators, contact_operators

# alpha0 = 60 has cos = 1/2, which hides factors of 2; 73 and 48 do not
SCENES = [Scene(L=6, alpha0=73.0, phig=-10.0), Scene(L=6, alpha0=48.0, phig=12.0, walls="fixed"),
          Scene(L=6, alpha0=60.0, kw=3.0), Scene(L=5, alpha0=73.0, walls="fixed", rotating="eta")]
IDS = [f"a{s.alpha0:g}-{s.walls}-{s.rotating}-kw{s.kw}" for s in SCENES]


def _ops_and_geometry(scene):
    return build_operators(scene), Geometry(scene.L, scene.alpha0)


def test_contacts_are_the_lattice_neighbours_in_the_documented_order():
    L = 7
    lat, geo = make_lattice(L), Geometry(L, 60.0)
    assert lat.n_contacts == L * (L - 1) == len(geo.contacts)
    np.testing.assert_array_equal(lat.c1, geo.lower)
    np.testing.assert_array_equal(lat.c2, geo.upper)
    np.testing.assert_array_equal(lat.is_eta, geo.is_eta)
    np.testing.assert_allclose(np.c_[lat.i + np.cos(geo.a0) * lat.j, np.sin(geo.a0) * lat.j], geo.pos, atol=1e-15)


@pytest.mark.parametrize("scene", SCENES, ids=IDS)
def test_operators_give_the_geometric_relative_displacement_of_the_contact_points(scene):
    """Random translations and rotations of every disk: N is the separation along the line of
    centres, T the tangential displacement of the upper disk's contact point relative to the lower
    one's, along xi_perp / eta_perp; the slip enters as in eqs. (6)-(7)."""
    ops, geo = _ops_and_geometry(scene)
    rng = np.random.default_rng(7)
    u, phi = rng.standard_normal((geo.n, 2)), rng.standard_normal(geo.n)
    q = geo.q_of(u, phi)
    N_geo, T_geo = geo.normal_and_tangential(u, phi)
    # a fixed wall's own contacts (both disks on the wall) carry no tangential spring: the wall
    # prescribes their relative translation, so their N = 0 and their Coulomb limit is 0
    ci, cj = geo.contact_ij()
    on_wall = (geo.is_eta & (ci == 0)) | (~geo.is_eta & (cj == 0))
    live = ~on_wall if scene.walls == "fixed" else np.ones(len(on_wall), bool)
    np.testing.assert_array_equal(ops.loadable, live)
    assert np.abs((ops.BT @ q)[~live]).max(initial=0.0) == 0.0
    np.testing.assert_allclose(ops.BN @ q, N_geo, rtol=0, atol=1e-12)
    np.testing.assert_allclose((ops.BT @ q)[live], T_geo[live], rtol=0, atol=1e-12)
    Psi = rng.standard_normal(ops.lat.n_contacts)
    N, T = ops.forces(q, Psi)
    np.testing.assert_allclose(T[live], (T_geo + sgn_paper(geo.is_eta) * Psi)[live], rtol=0, atol=1e-12)
    # the linearization is the small-motion limit of the exact rotation of each disk
    eps = 1e-6
    N_ex, T_ex = geo.normal_and_tangential(eps * u, eps * phi, exact_rotation=True)
    np.testing.assert_allclose(ops.BN @ (eps * q), N_ex, rtol=0, atol=20 * eps**2)
    np.testing.assert_allclose((ops.BT @ (eps * q))[live], T_ex[live], rtol=0, atol=20 * eps**2)


@pytest.mark.parametrize("alpha0", [60.0, 73.0])
def test_rigid_motion_of_the_whole_packing_loads_no_contact(alpha0):
    """A translation plus a rotation about any point, every disk turning with the body."""
    L = 7
    BN, BT, _ = contact_operators(make_lattice(L), np.radians(alpha0))
    geo = Geometry(L, alpha0)
    t, omega, pivot = np.array([0.3, -1.1]), 0.7, np.array([2.2, -0.4])
    u = t + omega * rot90(geo.pos - pivot)
    q = geo.q_of(u, np.full(geo.n, omega))
    assert np.abs(BN @ q).max() < 1e-13 and np.abs(BT @ q).max() < 1e-13
    # the same motion with the disks not turning shears every contact: the two contact points
    # part by omega across the line of centres (omega a from each disk, a = 1/2)
    q_no_spin = geo.q_of(u, np.zeros(geo.n))
    np.testing.assert_allclose(BT @ q_no_spin, omega * np.where(geo.is_eta, -1.0, 1.0), atol=1e-13)
    # a finite rigid rotation (exact matrices) is loaded only at second order
    eps = 1e-5
    R = np.array([[np.cos(eps), -np.sin(eps)], [np.sin(eps), np.cos(eps)]])
    u_ex = (geo.pos - pivot) @ R.T + pivot - geo.pos
    N_ex, T_ex = geo.normal_and_tangential(u_ex, np.full(geo.n, eps), exact_rotation=True)
    assert np.abs(N_ex).max() < 1e-14 and np.abs(T_ex).max() < 1e-14  # the geometry itself
    q_ex = geo.q_of(u_ex, np.full(geo.n, eps))
    assert np.abs(BN @ q_ex).max() < 10 * eps**2 * L and np.abs(BT @ q_ex).max() < 10 * eps**2 * L


def _two_disk_q(geo, lo, up, u_lo, u_up, phi_lo, phi_up):
    u, phi = np.zeros((geo.n, 2)), np.zeros(geo.n)
    u[lo], u[up], phi[lo], phi[up] = u_lo, u_up, phi_lo, phi_up
    return geo.q_of(u, phi)


@pytest.mark.parametrize("alpha0", [60.0, 73.0])
def test_rolling_without_slipping_on_a_neighbour_has_no_tangential_displacement(alpha0):
    """On every xi and eta contact: the lower disk held, the upper one rolled along the tangent by
    s and turned so that its contact point stays on the lower disk's (by s / a = 2 s); sliding the
    same distance without turning gives T = s."""
    L = 5
    BN, BT, _ = contact_operators(make_lattice(L), np.radians(alpha0))
    geo = Geometry(L, alpha0)
    d, tan = geo.direction(), geo.tangent()
    s = 0.01
    for c, (lo, up, _) in enumerate(geo.contacts):
        arm = -0.5 * d[c]  # upper centre -> contact point
        spin = rot90(arm)  # motion of that point per unit rotation
        phi_roll = -s * (tan[c] @ spin) / (spin @ spin)  # s tan + phi_roll spin = 0
        q = _two_disk_q(geo, lo, up, 0.0, s * tan[c], 0.0, phi_roll)
        assert abs(phi_roll) == pytest.approx(2 * s, rel=1e-12)
        assert abs((BT @ q)[c]) < 1e-15 and abs((BN @ q)[c]) < 1e-15
        q = _two_disk_q(geo, lo, up, 0.0, s * tan[c], 0.0, 0.0)
        assert (BT @ q)[c] == pytest.approx(s, rel=1e-12) and abs((BN @ q)[c]) < 1e-15
        # two disks turning against each other like gears roll on each other too
        q = _two_disk_q(geo, lo, up, 0.0, 0.0, 0.3, -0.3)
        assert abs((BT @ q)[c]) < 1e-15


@pytest.mark.parametrize("alpha0", [60.0, 73.0])
def test_turning_one_disk_moves_the_contact_point_with_lever_arm_one_half(alpha0):
    """A rotation phi of one disk alone moves its contact point by a phi = phi / 2 (2a = 1) across
    the line of centres, in the sense given by counter-clockwise phi; nothing along it."""
    L = 5
    BN, BT, _ = contact_operators(make_lattice(L), np.radians(alpha0))
    geo = Geometry(L, alpha0)
    d, tan = geo.direction(), geo.tangent()
    phi = 0.02
    for c, (lo, up, _) in enumerate(geo.contacts):
        # the lower disk's point sits at +d/2 from its centre and moves by phi rot90(d/2)
        q = _two_disk_q(geo, lo, up, 0.0, 0.0, phi, 0.0)
        expect = -(phi * rot90(0.5 * d[c])) @ tan[c]
        assert abs(expect) == pytest.approx(0.5 * phi, rel=1e-12)
        assert (BT @ q)[c] == pytest.approx(expect, rel=1e-12) and (BN @ q)[c] == 0
        q = _two_disk_q(geo, lo, up, 0.0, 0.0, 0.0, phi)
        expect = (phi * rot90(-0.5 * d[c])) @ tan[c]
        assert (BT @ q)[c] == pytest.approx(expect, rel=1e-12) and (BN @ q)[c] == 0


def _wall_point_motion(geo, scene, theta, feet, wall):
    """Displacement of the points ``feet`` of one wall when the rotating wall has turned by theta
    (clockwise xi-wall about the foot of (0,0) on it, counter-clockwise eta-wall about its foot)."""
    if scene.rotating != wall:
        return np.zeros_like(feet)
    if wall == "xi":
        return -theta * rot90(feet - (-0.5 * geo.xi_perp))
    return theta * rot90(feet - (-0.5 * geo.eta_perp))


@pytest.mark.parametrize("scene", [Scene(L=6, alpha0=73.0), Scene(L=6, alpha0=48.0, walls="fixed"),
                                   Scene(L=6, alpha0=73.0, rotating="eta"),
                                   Scene(L=6, alpha0=73.0, walls="fixed", rotating="eta")],
                         ids=["sliding-xi", "fixed-xi", "sliding-eta", "fixed-eta"])
def test_rigid_walls_move_wall_particles_with_the_wall(scene):
    """Whatever the free unknowns, q = P q_r + theta w puts every wall particle's displacement
    normal to its wall at the wall's own motion at the particle's foot (sliding walls), and its
    whole displacement there (fixed walls); interior particles are left free."""
    ops, geo = _ops_and_geometry(scene)
    rng = np.random.default_rng(3)
    theta = 0.37
    q = ops.expand(rng.standard_normal(ops.K.shape[0]), theta)
    n = geo.n
    u = geo.cartesian(q[:n], q[n : 2 * n])
    ij = np.array(geo.sites)
    for wall, on, normal, tangent in (("xi", ij[:, 1] == 0, geo.xi_perp, geo.xi),
                                      ("eta", ij[:, 0] == 0, geo.eta_perp, geo.eta)):
        feet = geo.pos[on] - 0.5 * normal
        w = _wall_point_motion(geo, scene, theta, feet, wall)
        np.testing.assert_allclose(u[on] @ normal, w @ normal, atol=1e-12)
        if scene.walls == "fixed":
            np.testing.assert_allclose(u[on] @ tangent, w @ tangent, atol=1e-12)
        else:
            assert np.abs(u[on][1:] @ tangent).min() > 1e-3  # free along the wall
    interior = (ij[:, 0] > 0) & (ij[:, 1] > 0)
    assert np.abs(u[interior]).min() > 1e-4


def test_elastic_wall_springs_stretch_by_the_gap_to_the_turned_wall():
    scene = Scene(L=6, alpha0=73.0, kw=2.5)
    ops, geo = _ops_and_geometry(scene)
    rng = np.random.default_rng(4)
    u, phi = rng.standard_normal((geo.n, 2)), rng.standard_normal(geo.n)
    theta = 0.8
    gap = ops.BW @ geo.q_of(u, phi) + theta * ops.h1
    ij = np.array(geo.sites)
    expect = []
    for wall, key, normal in (("xi", 1, geo.xi_perp), ("eta", 0, geo.eta_perp)):
        on = np.array([geo.site_of[(k, 0) if wall == "xi" else (0, k)] for k in range(scene.L)])
        assert np.all(ij[on, key] == 0)
        feet = geo.pos[on] - 0.5 * normal
        expect.append((u[on] - _wall_point_motion(geo, scene, theta, feet, wall)) @ normal)
    np.testing.assert_allclose(gap, np.concatenate(expect), atol=1e-12)


@pytest.mark.parametrize("alpha0,phig", [(60.0, -15.0), (73.0, 20.0), (48.0, -23.0), (110.0, 5.0)])
def test_gravity_components_follow_from_the_tilted_bisector(alpha0, phig):
    g_xi, g_eta = gravity_oblique(alpha0, phig)
    g = gravity_cartesian(alpha0, phig)
    # the paper's remark fixes the sense of phi_g
    assert (g_eta < g_xi) == (phig < 0)
    sc = Scene(L=5, alpha0=alpha0, phig=phig)
    assert sc.g_xi == pytest.approx(g_xi, rel=1e-13) and sc.g_eta == pytest.approx(g_eta, rel=1e-13)
    np.testing.assert_allclose(sc.gravity, g, rtol=1e-13)
    # eq. (9): the gravitational energy of a displacement is -g . u per particle (m = 1)
    ops, geo = _ops_and_geometry(sc)
    u = np.random.default_rng(5).standard_normal((geo.n, 2))
    q = geo.q_of(u, np.zeros(geo.n))
    assert ops.G @ q == pytest.approx(-(u @ g).sum(), rel=1e-12)


def test_gravity_of_the_paper_scene_has_the_documented_values():
    g_xi, g_eta = gravity_oblique(60.0, -15.0)
    assert round(g_xi, 4) == 0.8165 and round(g_eta, 4) == 0.2989
