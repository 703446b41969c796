"""ParaView output: one ``.vtu`` pair per snapshot (the particles with their contacts, and the
walls as their own piece) and a ``.pvd`` series over theta, for the model and for DEM runs.

Points are the particles' reference centres (units of 2a; z = 0). Displacements are in the
model's unit m g / k_n, about 1e-9 diameters for the DEM: use ParaView's *Warp By Vector* on
``displacement`` with a large scale factor to see the deformation. Cells: one vertex per
particle (``radius``, ``U``, ``V``, ``Phi`` as point data) and one line per contact (``N``, ``T``,
``dPsi`` = Psi - Psi0, ``slipped``, ``tension``, ``dir`` 0 xi / 1 eta as cell data).
Written with meshio (its XML VTU writer), the series index with the standard library's XML.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np

from .lattice import cartesian_displacement, site_positions

CONTACT_FIELDS = ("N", "T", "dPsi", "slipped", "tension", "dir")


def particles_mesh(xy, disp, Phi, radius, c1, c2, contact_data: dict, point_data: dict | None = None) -> meshio.Mesh:
    """Particles at ``xy`` (n, 2) with Cartesian ``disp`` (n, 2), and the contacts ``c1 - c2``."""
    n = len(xy)
    points = np.column_stack([xy, np.zeros(n)])
    cells = [("vertex", np.arange(n).reshape(-1, 1)), ("line", np.column_stack([c1, c2]))]
    pdata = {"displacement": np.column_stack([disp, np.zeros(n)]), "Phi": np.asarray(Phi, float),
             "radius": np.full(n, float(radius))}
    pdata.update(point_data or {})
    # meshio keeps cell data per cell block: the vertices carry NaN for contact quantities
    cdata = {k: [np.full(n, np.nan), np.asarray(v, float)] for k, v in contact_data.items()}
    return meshio.Mesh(points, cells, point_data=pdata, cell_data=cdata)


def walls_mesh(scene, length: float | None = None) -> meshio.Mesh:
    """The two walls as lines from the pivot region along xi and eta (reference geometry:
    the wall's opening, ~1e-9 rad, is far below what a picture shows)."""
    length = float(scene.L + 1) if length is None else length
    a = 0.5
    xi_foot = -a * np.array(scene.xi_perp)
    eta_foot = -a * np.array(scene.eta_perp)
    pts = np.array([xi_foot - np.array(scene.xi), xi_foot + length * np.array(scene.xi),
                    eta_foot - np.array(scene.eta), eta_foot + length * np.array(scene.eta)])
    points = np.column_stack([pts, np.zeros(4)])
    wall = np.array([0.0, 1.0])  # 0: xi-wall, 1: eta-wall
    turning = np.array([scene.rotating == "xi", scene.rotating == "eta"], float)
    return meshio.Mesh(points, [("line", np.array([[0, 1], [2, 3]]))], cell_data={"wall": [wall], "turning": [turning]})


def model_meshes(ops, q, N, T, Psi, Psi0, slipped):
    """The model's state as (particles, walls) meshes."""
    lat, sc = ops.lat, ops.scene
    n = lat.n_sites
    U, V, Phi = q[:n], q[n:2 * n], q[2 * n:]
    contact = dict(N=N, T=T, dPsi=Psi - Psi0, slipped=np.asarray(slipped, float), tension=(N > 0).astype(float),
                   dir=lat.is_eta.astype(float))
    return (particles_mesh(site_positions(lat, sc.a0), cartesian_displacement(U, V, sc.a0), Phi, 0.5, lat.c1, lat.c2,
                           contact, dict(U=U, V=V)), walls_mesh(sc))


def write_snapshot(folder: Path, meshes) -> list:
    """``particles.vtu`` and ``walls.vtu`` in ``folder``; their paths."""
    folder = Path(folder)
    paths = [folder / "particles.vtu", folder / "walls.vtu"]
    for mesh, path in zip(meshes, paths):
        meshio.write(path, mesh, file_format="vtu", binary=True, compression="zlib")
    return paths


def pvd_text(entries) -> str:
    """A ParaView collection: ``entries`` = [(theta, part, relative file), ...]."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for theta, part, file in entries:
        ET.SubElement(coll, "DataSet", timestep=repr(float(theta)), group="", part=str(part), file=str(file))
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def series_entries(snapshot_folders) -> list:
    """The collection entries of ``[(theta, folder name), ...]`` (particles part 0, walls part 1)."""
    out = []
    for theta, name in sorted(snapshot_folders):
        out += [(theta, 0, f"{name}/particles.vtu"), (theta, 1, f"{name}/walls.vtu")]
    return out
