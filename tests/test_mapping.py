"""comparisons.mapping on synthetic DEM tables: a stand-in for a finished run whose bodies and
contacts are built from chosen N, T, slips and disk motions with the reader's sign conventions
(dem_reference/reader.py: ``Fn`` compressive positive, ``Ft`` on the lower site along xi_perp /
eta_perp), so the mapping is checked without an engine and without the model's operators."""
import numpy as np
import pandas as pd
import pytest
from independent_geometry import Geometry, sgn_paper

from comparisons.mapping import dem_fields, dem_q, model_fields
from dem_reference.reader import BODY_COLUMNS, CONTACT_COLUMNS
from linmodel import Scene, simulate
from linmodel.operators import build_operators


class FakeRun:
    """``contacts(theta)`` and ``bodies(theta)`` in the reader's columns, from per-theta states
    ``(u, phi, N, T, present)``: Cartesian displacements (m g / k_n), rotations (model Phi), and
    the model's N and T."""

    def __init__(self, scene, geo, states, rot_per_phi=1e-9):
        self.scene, self.geo, self.states, self.rot_per_phi = scene, geo, states, rot_per_phi

    def bodies(self, theta):
        u, phi, *_ = self.states[theta]
        ij = np.array(self.geo.sites)
        df = pd.DataFrame({"i": ij[:, 0], "j": ij[:, 1], "x": self.geo.pos[:, 0], "y": self.geo.pos[:, 1],
                           "ux": u[:, 0], "uy": u[:, 1], "rot": phi * self.rot_per_phi, "Phi": phi,
                           "vx": 0.0, "vy": 0.0})
        return df[BODY_COLUMNS]

    def contacts(self, theta):
        _, _, N, T, present = self.states[theta]
        geo, kt = self.geo, self.scene.kt
        ci, cj = geo.contact_ij()
        d, tan = geo.direction(), geo.tangent()
        Fn = np.where(present, -N, 0.0)  # compressive positive
        Ft = np.where(present, kt * T, 0.0)  # on the lower site, along xi_perp / eta_perp
        f_low = -Fn[:, None] * d + Ft[:, None] * tan  # the upper disk pushes the lower one back
        mid = 0.5 * (geo.pos[geo.lower] + geo.pos[geo.upper])
        ratio = np.where(Fn > 0, np.abs(Ft) / (self.scene.mu * np.where(Fn > 0, Fn, 1.0)), 0.0)
        df = pd.DataFrame({"i": ci, "j": cj, "dir": np.where(geo.is_eta, "eta", "xi"), "present": present,
                           "Fn": Fn, "Ft": Ft, "fx": f_low[:, 0], "fy": f_low[:, 1], "cx": mid[:, 0],
                           "cy": mid[:, 1], "nx": d[:, 0], "ny": d[:, 1], "overlap": np.maximum(-N, 0),
                           "ratio": ratio, "sliding": ratio >= 1 - 1e-6})
        return df[CONTACT_COLUMNS]


def _synthetic(scene, seed=0, opened=()):
    """Settled state at theta = 0 (T = 0), and a state at theta = 2 with chosen N, slips and motion."""
    geo = Geometry(scene.L, scene.alpha0)
    rng = np.random.default_rng(seed)
    nc = len(geo.contacts)
    u0, phi0 = rng.standard_normal((geo.n, 2)), 0.1 * rng.standard_normal(geo.n)
    du, dphi = rng.standard_normal((geo.n, 2)), rng.standard_normal(geo.n)
    N0, N = -rng.uniform(1, 5, nc), -rng.uniform(0.5, 5, nc)
    N[3] = 0.4  # one contact in tension: the sign must survive the mapping
    dPsi = rng.standard_normal(nc)
    _, T_geo = geo.normal_and_tangential(du, dphi)
    T = T_geo + sgn_paper(geo.is_eta) * dPsi  # eqs. (6)-(7) since T was zeroed at theta = 0
    present = np.ones(nc, bool)
    present[list(opened)] = False
    states = {0.0: (u0, phi0, N0, np.zeros(nc), np.ones(nc, bool)), 2.0: (u0 + du, phi0 + dphi, N, T, present)}
    return FakeRun(scene, geo, states), geo, dict(du=du, dphi=dphi, N=N, T=T, dPsi=dPsi, present=present)


@pytest.mark.parametrize("scene", [Scene(L=6, alpha0=73.0, kt=0.1), Scene(L=5, alpha0=48.0, kt=0.35, phig=10.0)],
                         ids=["a73-kt0.1", "a48-kt0.35"])
def test_dem_fields_recover_the_chosen_forces_motion_and_slips(scene):
    run, geo, want = _synthetic(scene, opened=(5, 17))
    ops = build_operators(scene)
    f = dem_fields(run, 2.0, ops)
    np.testing.assert_allclose(f["N"][want["present"]], want["N"][want["present"]], rtol=1e-13)
    assert f["N"][3] > 0 and np.all(f["N"][want["present"] & (want["N"] < 0)] < 0)
    # T is the tangential force over k_t, in the model's unit of displacement
    np.testing.assert_allclose(f["T"][want["present"]], want["T"][want["present"]], rtol=1e-12)
    np.testing.assert_allclose(f["q"], geo.q_of(want["du"], want["dphi"]), rtol=1e-13, atol=1e-13)
    ok = want["present"]
    np.testing.assert_allclose(f["dPsi"][ok], want["dPsi"][ok], rtol=0, atol=1e-11)
    np.testing.assert_array_equal(f["present"], ok)
    assert np.all(f["dPsi"][~ok] == 0)  # an opened contact has lost its shear history


def test_dem_q_takes_oblique_components_along_xi_and_eta():
    """A disk moved along eta_perp has V = 0 (it is perpendicular to eta), one moved along xi_perp
    has U = 0, and one moved along xi has U = 1 and V = cos alpha0."""
    scene = Scene(L=3, alpha0=73.0)
    geo = Geometry(3, 73.0)
    zero = pd.DataFrame({"ux": np.zeros(geo.n), "uy": np.zeros(geo.n), "Phi": np.zeros(geo.n)})
    n = geo.n
    for move, U, V in ((geo.eta_perp, np.sin(geo.a0), 0.0), (geo.xi_perp, 0.0, np.sin(geo.a0)),
                       (geo.xi, 1.0, np.cos(geo.a0))):
        b = zero.copy()
        b.loc[2, ["ux", "uy"]] = move
        b.loc[2, "Phi"] = 0.25
        q = dem_q(b, zero, scene)
        assert q[2] == pytest.approx(U, abs=1e-15) and q[n + 2] == pytest.approx(V, abs=1e-15)
        assert q[2 * n + 2] == 0.25 and not np.delete(q, [2, n + 2, 2 * n + 2]).any()


def test_dem_fields_measure_motion_and_slip_from_the_settled_state():
    """Only changes since friction was switched on count: moving the settled state rigidly
    changes neither q nor the slips."""
    scene = Scene(L=5, alpha0=73.0, kt=0.2)
    run, geo, want = _synthetic(scene, seed=3)
    ops = build_operators(scene)
    shift = np.array([0.7, -0.2])
    moved = {th: (u + shift, phi, N, T, p) for th, (u, phi, N, T, p) in run.states.items()}
    a = dem_fields(run, 2.0, ops)
    b = dem_fields(FakeRun(scene, geo, moved), 2.0, ops)
    np.testing.assert_allclose(b["q"], a["q"], atol=1e-13)
    np.testing.assert_allclose(b["dPsi"], want["dPsi"], atol=1e-11)


def test_model_state_written_as_dem_tables_maps_back_to_the_model_slip():
    """Round trip through the DEM vocabulary: the model's own snapshot (L = 14, theta = 5, after
    slip began) written as engine tables and mapped back gives the model's N, T, q and Psi - Psi0."""
    sc = Scene(L=14)
    res = simulate(sc, theta_end=5, dtheta=1e-3, snapshots=[0.0, 5])
    ops, geo = res.ops, Geometry(sc.L, sc.alpha0)
    n = geo.n
    states = {}
    for th in (0.0, 5.0):
        s = res.state(th)
        states[th] = (geo.cartesian(s.q[:n], s.q[n : 2 * n]), s.q[2 * n :], s.N, s.T, np.ones(ops.lat.n_contacts, bool))
    f = dem_fields(FakeRun(sc, geo, states), 5.0, ops)
    m = model_fields(res, 5.0)
    s0 = res.state(0.0)
    assert np.abs(m["dPsi"]).max() > 1  # slip has happened
    np.testing.assert_allclose(f["N"], m["N"], rtol=1e-13)
    np.testing.assert_allclose(f["T"], m["T"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(f["q"], m["q"] - s0.q, atol=1e-10 * np.abs(m["q"]).max())
    np.testing.assert_allclose(f["dPsi"], m["dPsi"], atol=1e-9 * np.abs(m["dPsi"]).max())


def _engine_snapshot(path, geo, units, kt, u, phi, N, T, rng):
    """A snapshot file in the runners' raw format (dem_reference/_script_template.py): per
    interaction ``id1, id2, kind, i, j``, normal and shear force *on id2*, contact point, unit
    normal from id1 to id2 and overlap, in engine units; bodies 0 and 1 are the walls."""
    body = np.arange(geo.n) + 2
    d, tan = geo.direction(), geo.tangent()
    ci, cj = geo.contact_ij()
    rows = []
    for c, (lo, up, direction) in enumerate(geo.contacts):
        f_low = N[c] * d[c] + kt * T[c] * tan[c]  # model units: the force on the lower disk
        id1, id2 = (lo, up) if rng.random() < 0.5 else (up, lo)  # engines do not sort pairs
        n = d[c] if id2 == up else -d[c]
        f2 = (-f_low if id2 == up else f_low) * units.force
        fn = (f2 @ n) * n
        fs = f2 - fn
        cp = units.diameter * 0.5 * (geo.pos[lo] + geo.pos[up])
        rows.append([body[id1], body[id2], 0 if direction == "xi" else 1, ci[c], cj[c], *fn, *fs, *cp, *n,
                     max(-N[c], 0.0) * units.displacement])
    ref = units.diameter * geo.pos
    ij = np.array(geo.sites)
    np.savez(path, contacts=np.array(rows, float), body_id=body, i=ij[:, 0], j=ij[:, 1],
             pos=ref + units.displacement * u, refpos=ref, rot=phi * units.displacement / units.diameter,
             vel=np.zeros((geo.n, 2)))


def test_engine_snapshot_through_the_reader_and_the_mapping_gives_the_chosen_state(tmp_path):
    """The whole engine-free chain: raw engine files -> DemRun tables (reader's signs and units)
    -> dem_fields, in units with m g != 1 and 2a != 1 so that no conversion can hide."""
    from dem_reference.reader import DemRun
    from dem_reference.units import Units

    scene = Scene(L=6, alpha0=73.0, kt=0.15)
    units = Units(diameter=2.0, m=3.0, g=1.5, kn=1e4)
    run, geo, want = _synthetic(scene, seed=5)
    rng = np.random.default_rng(6)
    snaps = []
    for k, th in enumerate((0.0, 2.0)):
        u, phi, N, T, _ = run.states[th]
        _engine_snapshot(tmp_path / f"snap_{k:03d}.npz", geo, units, scene.kt, u, phi, N, T, rng)
        snaps.append({"theta": th, "file": f"snap_{k:03d}.npz"})
    dem = DemRun(path=tmp_path, meta={"snapshots": snaps}, scene=scene, units=units, kw=100.0)
    c = dem.contacts(2.0)
    np.testing.assert_allclose(c["Fn"], -want["N"], rtol=1e-12)
    np.testing.assert_allclose(c["Ft"], scene.kt * want["T"], rtol=1e-11, atol=1e-12)
    f = dem_fields(dem, 2.0, build_operators(scene))
    np.testing.assert_allclose(f["N"], want["N"], rtol=1e-12)
    np.testing.assert_allclose(f["q"], geo.q_of(want["du"], want["dphi"]), atol=1e-8)
    np.testing.assert_allclose(f["dPsi"], want["dPsi"], atol=1e-8)
