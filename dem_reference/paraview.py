"""A finished DEM run as a ParaView series, in the same layout as the model's (linmodel.paraview):
one folder per snapshot with ``particles.vtu`` and ``walls.vtu``, and ``run.pvd`` over theta.

The particles carry the DEM's displacement since the friction switch (m g / k_n) and rotation
(the model's Phi), the contacts the DEM forces in the model's variables (``N = -F_n``,
``T = F_t / k_t``), the slip rebuilt as the comparison rebuilds it (dem_reference.mapping),
``slipped`` where a contact sits at its Coulomb limit and ``tension`` where it has opened."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from linmodel import infra, paraview
from linmodel.lattice import site_positions
from linmodel.operators import build_operators
from linmodel.outdir import OutputFolder
from linmodel.result import snapshot_name

from .mapping import dem_fields


def dem_meshes(run, theta: float, ops, bodies0):
    """(particles, walls) meshes of one snapshot; ``ops`` are the model operators of the run's scene."""
    lat = ops.lat
    f = dem_fields(run, theta, ops, bodies0=bodies0)
    c = run.contacts(theta).iloc[: lat.n_contacts]
    b = run.bodies(theta)
    d = np.column_stack([b["ux"] - bodies0["ux"], b["uy"] - bodies0["uy"]])
    n = lat.n_sites
    contact = dict(N=f["N"], T=f["T"], dPsi=f["dPsi"], slipped=c["sliding"].to_numpy(float),
                   tension=(~f["present"]).astype(float), dir=lat.is_eta.astype(float))
    return (paraview.particles_mesh(site_positions(lat, run.scene.a0), d, f["q"][2 * n:], 0.5, lat.c1, lat.c2, contact,
                                    dict(U=f["q"][:n], V=f["q"][n:2 * n])),
            paraview.walls_mesh(run.scene))


def write_series(run, out, overwrite: bool = False) -> Path:
    """Every snapshot of ``run`` (a ``DemRun``) into the folder ``out``; the .pvd file."""
    ops = build_operators(run.scene)
    b0 = run.bodies(0.0)
    written = []
    outputs = ["run.pvd"] + [snapshot_name(t) for t in run.thetas]
    with OutputFolder(out, "dem_reference paraview", overwrite=overwrite, outputs=outputs) as folder:
        for theta in run.thetas:
            name = snapshot_name(theta)
            with folder.folder(name) as d:
                paraview.write_snapshot(d, dem_meshes(run, theta, ops, b0))
            written.append((theta, name))
        pvd = folder.record("run.pvd")
        infra.write_text(pvd, paraview.pvd_text(paraview.series_entries(written)))
    return pvd
