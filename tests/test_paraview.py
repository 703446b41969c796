"""ParaView output, read back with the writer's own library (meshio), against the state it was
written from and the lattice geometry written down independently."""
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from linmodel import Scene, simulate


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pv") / "run"
    res = simulate(Scene(L=9), theta_end=4, dtheta=1e-3, snapshots=[1.0, 4.0], out=out)
    return out, res


def test_series_lists_every_snapshot_with_particles_and_walls(run):
    out, res = run
    root = ET.parse(out / "run.pvd").getroot()
    sets = [(float(d.get("timestep")), d.get("part"), d.get("file")) for d in root.iter("DataSet")]
    assert sets == [(1.0, "0", "theta_1.0000/particles.vtu"), (1.0, "1", "theta_1.0000/walls.vtu"),
                    (4.0, "0", "theta_4.0000/particles.vtu"), (4.0, "1", "theta_4.0000/walls.vtu")]
    for _, _, f in sets:
        assert (out / f).is_file()


def test_particles_read_back_hold_the_state(run):
    out, res = run
    m = meshio.read(out / "theta_4.0000" / "particles.vtu")
    lat, s = res.ops.lat, res.state(4.0)
    n = lat.n_sites
    # reference centres x = i + j cos a0, y = j sin a0 (2a = 1), written down here, not taken from the code
    a0 = np.radians(60.0)
    np.testing.assert_allclose(m.points[:, 0], lat.i + lat.j * np.cos(a0), atol=1e-12)
    np.testing.assert_allclose(m.points[:, 1], lat.j * np.sin(a0), atol=1e-12)
    # U = xi . d and V = eta . d of the written Cartesian displacement give the state back (eq. (1))
    d = m.point_data["displacement"]
    np.testing.assert_allclose(d[:, 0], s.q[:n], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.cos(a0) * d[:, 0] + np.sin(a0) * d[:, 1], s.q[n:2 * n], rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(m.point_data["Phi"], s.q[2 * n:])
    lines = dict(zip([c.type for c in m.cells], m.cells))["line"].data
    assert lines.shape == (lat.n_contacts, 2)
    k = [c.type for c in m.cells].index("line")
    np.testing.assert_allclose(m.cell_data["N"][k], s.N)
    np.testing.assert_allclose(m.cell_data["dPsi"][k], s.Psi - res.Psi0)
    assert m.cell_data["slipped"][k].sum() == s.slipped.sum() and (m.cell_data["dPsi"][k] != 0).any()
    # each line joins two lattice neighbours, one diameter apart
    length = np.linalg.norm(m.points[lines[:, 0]] - m.points[lines[:, 1]], axis=1)
    np.testing.assert_allclose(length, 1.0, atol=1e-12)


def test_walls_are_their_own_piece_along_xi_and_eta(run):
    out, _ = run
    w = meshio.read(out / "theta_1.0000" / "walls.vtu")
    seg = w.points[w.cells[0].data]
    direction = [(s[1] - s[0])[:2] / np.linalg.norm(s[1] - s[0]) for s in seg]
    np.testing.assert_allclose(direction[0], [1, 0], atol=1e-12)
    np.testing.assert_allclose(direction[1], [0.5, np.sqrt(3) / 2], atol=1e-12)
    assert list(w.cell_data["turning"][0]) == [1.0, 0.0]
