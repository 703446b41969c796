"""The LIGGGHTS deck's two kinds of data file: the disks (``read_data``: ids, types by the
parity of ``i + j``, diameters, densities, positions in the engine frame) and each wall as an
ASCII STL strip of near-square triangles."""
from __future__ import annotations

import math

import numpy as np

from ..start import start_positions
from .layout import DeckGeometry


def _fmt(x):
    return f"{x:.17g}"


def data_text(dg: DeckGeometry) -> str:
    g = dg.g
    u = g.units
    fr = dg.frame
    lig = fr.to_lig(start_positions(g))
    nodes = np.vstack([fr.to_lig(dg.wall_nodes(w)) for w in ("xi", "eta")] + [lig])
    lo, hi = nodes.min(axis=0) - 2.0 * g.D, nodes.max(axis=0) + 2.0 * g.D
    density = u.m / (math.pi * g.a ** 2)   # 2-D: mass = density * area
    lines = [f"LIGGGHTS data file: {g.scene.n_sites} disks of Kitsunezaki's V-container "
             f"(dem_reference.liggghts.deck); columns: id type diameter density x y z",
             "", f"{g.scene.n_sites} atoms", "3 atom types", "",
             f"{_fmt(lo[0])} {_fmt(hi[0])} xlo xhi", f"{_fmt(lo[1])} {_fmt(hi[1])} ylo yhi",
             f"{_fmt(-0.5 * g.D)} {_fmt(0.5 * g.D)} zlo zhi", "", "Atoms", ""]
    include_diag = g.protocol.include_diagonal
    for k, ((i, j), p) in enumerate(zip(g.sites, lig)):
        typ = 1 if (include_diag or (i + j) % 2 == 0) else 2
        lines.append(f"{k + 1} {typ} {_fmt(g.D)} {_fmt(density)} {_fmt(p[0])} {_fmt(p[1])} 0")
    return "\n".join(lines) + "\n"


def stl_text(dg: DeckGeometry, wall: str) -> str:
    """ASCII STL of one wall: a strip of near-square triangles spanning the periodic z."""
    fr = dg.frame
    nodes = fr.to_lig(dg.wall_nodes(wall))
    n_in = dg.g.wall_dirs(wall)[1] @ fr.R.T
    z0, z1 = -0.5 * dg.g.D, 0.5 * dg.g.D
    out = [f"solid {wall}_wall"]

    def facet(p1, p2, p3):
        out.append(f"  facet normal {_fmt(n_in[0])} {_fmt(n_in[1])} 0")
        out.append("    outer loop")
        for p in (p1, p2, p3):
            out.append(f"      vertex {_fmt(p[0])} {_fmt(p[1])} {_fmt(p[2])}")
        out.append("    endloop")
        out.append("  endfacet")

    for a, b in zip(nodes[:-1], nodes[1:]):
        A0, A1 = (a[0], a[1], z0), (a[0], a[1], z1)
        B0, B1 = (b[0], b[1], z0), (b[0], b[1], z1)
        facet(A0, B0, B1)
        facet(A0, B1, A1)
    out.append(f"endsolid {wall}_wall")
    return "\n".join(out) + "\n"
