"""Every number a figure or a report row takes from a state, recomputed here from the picture.

Particle stress and the friction angle phi_c (Fig. 3(a)), the wall reactions, the wall torque
of every comparison (model side and DEM side) and the history's columns: each test builds its
expectation from explicit geometry (``independent_geometry``: no linmodel), hand-chosen forces,
or a law of statics the code does not use (the moment balance of the whole packing), never from
the function it checks.
"""
import numpy as np
import pytest
from independent_geometry import Geometry

from dem_reference.frames import Frames, RawFrame
from dem_reference.geometry import Geometry as DemGeometry
from dem_reference.protocol import Protocol
from linmodel import Scene, simulate
from linmodel.equilibrium import wall_reactions, wall_torque
from linmodel.observables import friction_angle, particle_stress
from linmodel.operators import build_operators

A_RADIUS = 0.5  # 2a = 1


def _contact_forces(geo, N, T, kt):
    """Force of each contact on its lower disk, eq. (3)-4: ``N n + k_t T n_perp`` with ``n`` the unit
    vector from the lower centre to the upper one and ``n_perp`` the inward normal of the wall
    parallel to it (``xi_perp`` for xi contacts, ``eta_perp`` for eta contacts)."""
    d = geo.pos[geo.upper] - geo.pos[geo.lower]
    n = d / np.linalg.norm(d, axis=1)[:, None]
    perp = np.where(geo.is_eta[:, None], geo.eta_perp, geo.xi_perp)
    return N[:, None] * n + kt * T[:, None] * perp


def _gravity(scene):
    """|g| = 1 along the bisector of the V tilted by phi_g (conventions: phi_g < 0 loads the xi-wall more)."""
    ang = np.radians(scene.alpha0 / 2 + scene.phig)
    return -np.array([np.cos(ang), np.sin(ang)])


def _hand_reactions(geo, scene, f):
    """Normal wall reactions from each wall disk's force balance: ``R = -(F + g) . n`` with ``F``
    the contact forces on it; the corner disk (0,0) touches both walls, a 2x2 solve."""
    F = np.tile(_gravity(scene), (geo.n, 1))
    for c, (lo, up) in enumerate(zip(geo.lower, geo.upper)):
        F[lo] += f[c]
        F[up] -= f[c]
    Rx = np.array([-(F[geo.site_of[(i, 0)]] @ geo.xi_perp) for i in range(scene.L)])
    Re = np.array([-(F[geo.site_of[(0, j)]] @ geo.eta_perp) for j in range(scene.L)])
    Rx[0], Re[0] = np.linalg.solve(np.column_stack([geo.xi_perp, geo.eta_perp]), -F[0])
    return Rx, Re


def _hand_stress(geo, scene, f, Rx, Re):
    """``sigma_p = sum over the contacts of p of (force on p) (x) (contact point - centre of p)``,
    contact points from the picture: half-way between two centres, ``a`` behind the centre along
    the wall normal for a wall."""
    S = np.zeros((geo.n, 2, 2))
    for c, (lo, up) in enumerate(zip(geo.lower, geo.upper)):
        cp = 0.5 * (geo.pos[lo] + geo.pos[up])
        S[lo] += np.outer(f[c], cp - geo.pos[lo])
        S[up] += np.outer(-f[c], cp - geo.pos[up])
    for i in range(scene.L):
        s = geo.site_of[(i, 0)]
        S[s] += np.outer(Rx[i] * geo.xi_perp, -A_RADIUS * geo.xi_perp)
    for j in range(scene.L):
        s = geo.site_of[(0, j)]
        S[s] += np.outer(Re[j] * geo.eta_perp, -A_RADIUS * geo.eta_perp)
    return S


@pytest.mark.parametrize("L", [2, 4], ids=["3 particles", "10 particles"])
def test_particle_stress_equals_the_sum_of_force_times_branch_vector_computed_by_hand(L):
    """Chosen forces (not an equilibrium) on the 3- and 10-particle triangles at alpha0 = 70
    (so no diagonal pair touches): the stress of every particle, wall reactions included, against
    the sum over its contacts written out from the picture."""
    scene = Scene(L=L, mu=0.5, kt=0.3, alpha0=70.0, phig=-10.0)
    ops = build_operators(scene)
    geo = Geometry(L, scene.alpha0)
    assert np.array_equal(ops.lat.c1, geo.lower) and np.array_equal(ops.lat.c2, geo.upper)
    rng = np.random.default_rng(L)
    N = -rng.uniform(0.5, 3.0, len(geo.contacts))
    T = rng.uniform(-2.0, 2.0, len(geo.contacts))
    f = _contact_forces(geo, N, T, scene.kt)
    Rx, Re = _hand_reactions(geo, scene, f)
    rx, re = wall_reactions(ops, N, T)
    np.testing.assert_allclose(rx, Rx, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(re, Re, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(particle_stress(ops, N, T), _hand_stress(geo, scene, f, Rx, Re), rtol=1e-13,
                               atol=1e-13)


def test_particle_stress_of_one_loaded_contact_by_hand():
    """L = 2 with only the xi contact (0,0)-(1,0) loaded, N = -2, T = 1, k_t = 1/2: on (0,0) the
    force is (-2, 1/2) at branch (1/2, 0), so sigma_xx = -1, sigma_yx = 1/4; (1,0) gets the
    opposite force at the opposite branch, the same tensor. The walls carry the rest."""
    scene = Scene(L=2, mu=0.5, kt=0.5, alpha0=70.0, phig=0.0)
    ops = build_operators(scene)
    N, T = np.zeros(2), np.zeros(2)
    N[ops.lat.contact_id(0, 0, "xi")], T[ops.lat.contact_id(0, 0, "xi")] = -2.0, 1.0
    S = particle_stress(ops, N, T)
    geo = Geometry(2, 70.0)
    Rx, Re = _hand_reactions(geo, scene, _contact_forces(geo, N, T, scene.kt))
    contact_part = np.array([[-1.0, 0.0], [0.25, 0.0]])
    s10 = ops.lat.index[1, 0]
    wall10 = np.outer(Rx[1] * geo.xi_perp, -0.5 * geo.xi_perp)
    np.testing.assert_allclose(S[s10], contact_part + wall10, atol=1e-15)


@pytest.mark.parametrize("s1,s2", [(-3.0, -1.0), (-1.0, -1.0), (-5.0, -0.2), (-2.0, 0.5)])
@pytest.mark.parametrize("rot", [0.0, 0.4, 1.2])
def test_friction_angle_is_the_mohr_coulomb_angle_of_the_principal_stresses(s1, s2, rot):
    """phi_c from principal stresses ``s1, s2`` (compressive negative) turned by ``rot``, with an
    antisymmetric part added (dropped by the definition): ``sin phi = |s1 - s2| / |s1 + s2|``,
    Mohr's circle touching the line of slope tan phi (not the code's ``cos phi = 2 sqrt(det)/|tr|``);
    90 degrees once a principal stress is tensile."""
    c, s = np.cos(rot), np.sin(rot)
    R = np.array([[c, -s], [s, c]])
    sym = R @ np.diag([s1, s2]) @ R.T
    S = (sym + np.array([[0.0, 0.3], [-0.3, 0.0]]))[None]
    phi = friction_angle(S)[0]
    want = 90.0 if s1 * s2 < 0 else np.degrees(np.arcsin(abs(s1 - s2) / abs(s1 + s2)))
    assert phi == pytest.approx(want, abs=1e-6)


def test_friction_angle_30_degrees_for_principal_stresses_three_to_one():
    assert friction_angle(np.diag([-3.0, -1.0])[None])[0] == pytest.approx(30.0, abs=1e-12)


def _moment(p, f):
    """z-component of ``p x f``."""
    return p[..., 0] * f[..., 1] - p[..., 1] * f[..., 0]


def _hand_torque(geo, Rx, Re, rotating):
    """Moment of the turning wall's reactions about its pivot, the foot of disk (0,0) on it,
    from the contact points ``x - a n``: positive where it resists the opening (the xi-wall turns
    clockwise, the eta-wall counter-clockwise)."""
    if rotating == "xi":
        pivot = -A_RADIUS * geo.xi_perp
        pts = np.array([geo.pos[geo.site_of[(i, 0)]] - A_RADIUS * geo.xi_perp for i in range(len(Rx))])
        return float(_moment(pts - pivot, Rx[:, None] * geo.xi_perp).sum())
    pivot = -A_RADIUS * geo.eta_perp
    pts = np.array([geo.pos[geo.site_of[(0, j)]] - A_RADIUS * geo.eta_perp for j in range(len(Re))])
    return -float(_moment(pts - pivot, Re[:, None] * geo.eta_perp).sum())


@pytest.mark.parametrize("rotating", ["xi", "eta"])
def test_wall_torque_is_the_moment_of_the_wall_reactions_about_the_pivot(rotating):
    scene = Scene(L=7, alpha0=64.0, rotating=rotating)
    ops = build_operators(scene)
    geo = Geometry(7, 64.0)
    rng = np.random.default_rng(1)
    Rx, Re = rng.uniform(0, 3, 7), rng.uniform(0, 3, 7)
    assert wall_torque(ops, Rx, Re) == pytest.approx(_hand_torque(geo, Rx, Re, rotating), rel=1e-13)


@pytest.mark.parametrize("scene", [Scene(L=12, mu=0.3), Scene(L=12, mu=0.3, kw=100.0),
                                   Scene(L=11, mu=0.15, rotating="eta", phig=8.0)],
                         ids=["rigid", "k_w = 100", "eta-wall turns"])
def test_wall_torque_in_equilibrium_balances_the_moments_of_gravity_and_the_other_wall(scene):
    """The whole packing in equilibrium: the moments of gravity (at the centres), of both walls'
    reactions (at their contact points) and of nothing else about the pivot sum to zero (contact
    forces are pairs at one point, each disk's torques balance, eq. (13)). So the torque the history
    reports, read before and after the onset of slip, must equal minus the moment of gravity and
    of the standing wall, which no code of the model computes."""
    res = simulate(scene, theta_end=1.6, dtheta=2e-3, snapshots=[0.4, 1.6])
    assert res.summary["n_slipped_total"] > 0, "the run must reach past the onset"
    geo = Geometry(scene.L, scene.alpha0)
    g = _gravity(scene)
    for th in (0.4, 1.6):
        s = res.state(th)
        Rx, Re = wall_reactions(res.ops, s.N, s.T, q=s.q, theta=th)
        if scene.rotating == "xi":
            pivot, other, Ro, sense = -A_RADIUS * geo.xi_perp, geo.eta_perp, Re, 1.0
            pts = np.array([geo.pos[geo.site_of[(0, j)]] for j in range(scene.L)]) - A_RADIUS * other
        else:
            pivot, other, Ro, sense = -A_RADIUS * geo.eta_perp, geo.xi_perp, Rx, -1.0
            pts = np.array([geo.pos[geo.site_of[(i, 0)]] for i in range(scene.L)]) - A_RADIUS * other
        m_grav = _moment(geo.pos - pivot, np.tile(g, (geo.n, 1))).sum()
        m_other = _moment(pts - pivot, Ro[:, None] * other).sum()
        hist = res.history.set_index("theta")["wall_torque"]
        torque = hist.loc[hist.index[np.argmin(np.abs(hist.index - th))]]
        assert torque == pytest.approx(-sense * (m_grav + m_other), rel=1e-8)


def test_history_columns_recomputed_from_the_snapshot():
    """total slip, eta slip, tension count and the largest Coulomb ratio of a history row, from the
    snapshot at the same theta by their definitions (|Psi - Psi0| summed; N > 0; k_t |T| / (-mu N))."""
    scene = Scene(L=14, mu=0.3)
    res = simulate(scene, theta_end=2.0, dtheta=2e-3, snapshots=[2.0], history_dtheta=0.5)
    s = res.state(2.0)
    row = res.history.iloc[-1]
    assert row["theta"] == pytest.approx(2.0)
    geo = Geometry(scene.L, scene.alpha0)
    d = np.abs(s.Psi - res.Psi0)
    assert row["total_slip"] == pytest.approx(d.sum(), rel=1e-14) and d.sum() > 0
    assert row["eta_slip"] == pytest.approx(d[geo.is_eta].sum(), rel=1e-14)
    assert row["n_tension"] == int((s.N > 0).sum())
    comp = s.N < 0
    ratio = scene.kt * np.abs(s.T[comp]) / (-scene.mu * s.N[comp])
    assert row["max_ratio"] == pytest.approx(ratio.max(), rel=1e-12)
    assert row["max_ratio"] == pytest.approx(1.0, abs=1e-9)  # slipping contacts sit on their limit


@pytest.mark.parametrize("rotating", ["xi", "eta"])
def test_dem_wall_torques_equal_the_moment_of_the_forces_summed_by_hand(tmp_path, rotating):
    """The DEM side, engine-free: a frame whose disk and wall forces are a model equilibrium at
    theta = 1 in DEM units. Its two torques (from the wall's contacts, and rebuilt from the disk
    forces and gravity on the wall row) must be the moment about the pivot of the wall forces,
    summed here from the contact points, and agree with the model's torque."""
    scene = Scene(L=9, mu=0.5, kw=100.0, rotating=rotating)
    res = simulate(scene, theta_end=1.0, dtheta=1e-2, snapshots=[1.0])
    s = res.state(1.0)
    geo = Geometry(scene.L, scene.alpha0)
    dem = DemGeometry(scene, Protocol(theta_end=1.0, snapshots=(1.0,)))
    u = dem.units
    assert u.diameter == 1 and u.m == 1 and u.g == 1  # forces in m g, lengths in 2a: no conversion left
    f = _contact_forces(geo, s.N, s.T, scene.kt)
    Rx, Re = wall_reactions(res.ops, s.N, s.T, q=s.q, theta=1.0)
    walls = [(0, geo.site_of[(i, 0)], Rx[i] * geo.xi_perp) for i in range(scene.L)]
    walls += [(1, geo.site_of[(0, j)], Re[j] * geo.eta_perp) for j in range(scene.L)]
    alpha = u.angle_from_theta(1.0)
    turned = dem.wall_frame(alpha)[1]
    for k, (w, disk, fw) in enumerate(walls):  # the turning wall's force along its turned normal
        if w == (0 if rotating == "xi" else 1):
            walls[k] = (w, disk, np.linalg.norm(fw) * np.sign(fw @ turned) * turned)
    fr = RawFrame(theta=1.0, alpha=alpha, iteration=0, time=0.0, rate=0.0, pos=geo.pos.copy(),
                  vel=np.zeros((geo.n, 2)), omega=np.zeros(geo.n), rot=np.zeros(geo.n),
                  pairs=np.column_stack([geo.lower, geo.upper]), f_pair=-f,
                  wall=np.array([w for w, _, _ in walls]), wall_disk=np.array([d for _, d, _ in walls]),
                  f_wall=np.array([fw for _, _, fw in walls]), wall_overlap=np.zeros(len(walls)))
    frames = Frames(dem, tmp_path)
    row = frames.history_row(fr, frames.contacts(fr))
    pivot = dem.pivot
    tw, _ = dem.wall_frame(alpha)
    sense = 1.0 if rotating == "xi" else -1.0
    turning = [(d, fw) for w, d, fw in walls if w == (0 if rotating == "xi" else 1)]
    n_w = dem.wall_frame(alpha)[1]
    pts = np.array([geo.pos[d] - A_RADIUS * n_w for d, _ in turning])
    hand = sense * _moment(pts - pivot, np.array([fw for _, fw in turning])).sum()
    assert row["torque_wall"] == pytest.approx(hand, rel=1e-9)
    assert row["torque_row"] == pytest.approx(hand, rel=1e-6)
    assert hand == pytest.approx(res.history["wall_torque"].iloc[-1], rel=1e-6)
    assert abs(tw @ n_w) < 1e-15


def test_dem_robust_onset_counts_first_row_contacts_that_have_been_at_their_limit(tmp_path):
    """The model's robust onset counts the first slip's row contacts that have slipped; a DEM
    contact that reached its limit and fell back below it still counts. Two frames, engine-free:
    in the first, three contacts of the row (chosen here by their lattice indices) are put on
    their Coulomb limit by hand, in the second they are back at half of it."""
    scene = Scene(L=9, mu=0.5)
    res = simulate(scene, theta_end=1.0, dtheta=1e-2, snapshots=[1.0])
    s = res.state(1.0)
    geo = Geometry(scene.L, scene.alpha0)
    dem = DemGeometry(scene, Protocol(theta_end=1.0, snapshots=(1.0,)))
    d = geo.pos[geo.upper] - geo.pos[geo.lower]
    n = d / np.linalg.norm(d, axis=1)[:, None]
    perp = np.where(geo.is_eta[:, None], geo.eta_perp, geo.xi_perp)
    # the surface row of eta contacts: upper disk on the free surface i + j = L - 1
    top = geo.is_eta & (np.array([sum(geo.sites[u]) for u in geo.upper]) == scene.L - 1)
    picked = np.flatnonzero(top)[:3]
    frames = Frames(dem, tmp_path)
    assert frames.first_row.sum() == top.sum()  # the row the model's first slip is on
    rows = []
    for share in (1.0, 0.5):
        t = scene.kt * s.T
        t[picked] = share * scene.mu * np.abs(s.N[picked]) * np.sign(s.T[picked])
        f = s.N[:, None] * n + t[:, None] * perp
        fr = RawFrame(theta=1.0, alpha=dem.units.angle_from_theta(1.0), iteration=0, time=0.0, rate=0.0,
                      pos=geo.pos.copy(), vel=np.zeros((geo.n, 2)), omega=np.zeros(geo.n), rot=np.zeros(geo.n),
                      pairs=np.column_stack([geo.lower, geo.upper]), f_pair=-f, wall=np.zeros(0, int),
                      wall_disk=np.zeros(0, int), f_wall=np.zeros((0, 2)), wall_overlap=np.zeros(0))
        rows.append(frames.history_row(fr, frames.contacts(fr)))
    assert [r["n_row_at_limit"] for r in rows] == [3, 0]
    assert [r["n_row_ever_at_limit"] for r in rows] == [3, 3]
