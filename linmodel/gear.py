"""The gear (alternating) part of the rotation field and the uniform shear of a deformation:
the measures behind Fig. 3(b) (docs/figures.md, benchmarks/bench_fig3b_corners.py).

The lattice is bipartite and ``T`` sees the rotations only through ``Phi_1 + Phi_2`` (eqs.
(6)-(7)), so ``Phi = (-1)^(i+j) A`` costs nothing when ``A`` is constant (the null mode, end of
Sec. 2) and only ``kt (dA/2)^2`` per contact when ``A`` varies: a soft band of gear modes. The
null mode's level of ``A`` is a convention (the solver pins ``Phi_00``, the output projects it
out), so only differences of ``A`` between places are physical. ``gear_amplitude`` gives ``A``
per site, defined so that every choice of the null mode shifts it by one constant;
``corner_contrast`` gives its mean at the two corners where the free surface meets a wall
minus its mean in the bulk near the apex, which no choice changes.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .lattice import cartesian_displacement
from .operators import Operators, loaded_sites


def stagger(lat) -> np.ndarray:
    """``(-1)^(i+j)`` per site."""
    return (-1.0) ** (lat.i + lat.j)


def gear_amplitude(ops: Operators, phi: np.ndarray) -> np.ndarray:
    """Local gear amplitude per site, ``A_s = (-1)^(i+j) (Phi_s - <Phi>_neighbours) / 2``, the
    neighbours being the sites it has a contact of the model with (``ops.loadable``).

    A smooth rotation gives ``A ~ 0``, a checkerboard ``(-1)^(i+j) a`` gives ``A = a``. Every
    lattice neighbour has the other parity, so adding the null mode ``c (-1)^(i+j)`` adds exactly
    ``c`` to every ``A_s`` (0 on a site without contacts, whose rotation is shown as 0):
    differences of ``A`` do not depend on how the mode is fixed."""
    lat = ops.lat
    n = lat.n_sites
    c1, c2 = lat.c1[ops.loadable], lat.c2[ops.loadable]
    rows, cols = np.r_[c1, c2], np.r_[c2, c1]
    adj = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    deg = np.asarray(adj.sum(axis=1)).ravel()
    nb = (adj @ phi) / np.maximum(deg, 1)
    return stagger(lat) * (phi - nb) / 2


def regions(lat, k: int = 6) -> dict:
    """Site masks: ``corner_xi`` (the sites within ``k`` rows of both the free surface and the
    xi-wall, at the corner (L-1, 0)), ``corner_eta`` (the same at (0, L-1)), ``bulk`` (sites with ``i, j >= 2`` and
    ``i + j <= L/3``, near the apex, which stay stuck up to theta = 20 in the paper scene)."""
    d = lat.L - 1 - lat.i - lat.j
    return {"corner_xi": (lat.j < k) & (d < k), "corner_eta": (lat.i < k) & (d < k),
            "bulk": (lat.i >= 2) & (lat.j >= 2) & (lat.i + lat.j <= lat.L // 3)}


def corner_contrast(ops: Operators, phi: np.ndarray, k: int = 6) -> dict:
    """Mean gear amplitude at each corner minus the bulk's (``regions``), the bulk's own mean
    in the null-mode convention of ``phi``, and the rms of the smooth part of ``phi`` in the
    bulk (``Phi - (-1)^(i+j) A``) as the scale: a dict of floats."""
    lat = ops.lat
    A = gear_amplitude(ops, phi)
    loaded = loaded_sites(lat, ops.loadable)  # a site without contacts is no part of the mode
    r = {name: m & loaded for name, m in regions(lat, k).items()}
    b = A[r["bulk"]].mean()
    smooth = phi - stagger(lat) * A
    return {"corner_xi": float(A[r["corner_xi"]].mean() - b), "corner_eta": float(A[r["corner_eta"]].mean() - b),
            "bulk_level": float(b), "bulk_smooth_rms": float(np.sqrt(np.mean(smooth[r["bulk"]] ** 2)))}


def uniform_shear(lat, alpha0_rad: float, dU: np.ndarray, dV: np.ndarray):
    """The least-squares uniform (affine) deformation of a displacement ``(dU, dV)`` (oblique
    components, eq. (1)) and the rotation the model's particles take in it.

    Returns ``(U_fit, V_fit, phi_fit, G)``: the fitted field at every site, the rotation and
    the Cartesian displacement gradient ``G`` (2 x 2, units of ``m g / k_n`` per ``2a``). In a
    uniform ``G`` a bulk particle's torque balance (eqs. (6)-(7), two xi and two eta contacts)
    gives ``Phi = (xi_perp . G xi - eta_perp . G eta) / 2``: the mean turn of the two lattice
    lines, ``omega`` for a rigid rotation, ``-gamma/2`` for the paper's shear ``v' = -theta i``."""
    c, s = np.cos(alpha0_rad), np.sin(alpha0_rad)
    X = np.column_stack([np.ones(lat.n_sites), lat.i + c * lat.j, s * lat.j])
    d = cartesian_displacement(dU, dV, alpha0_rad)
    coef = np.linalg.lstsq(X, d, rcond=None)[0]  # rows: offset, d/dx, d/dy
    fit = X @ coef
    G = coef[1:].T  # G[a, b] = d d_a / d x_b
    xi, eta = np.array([1.0, 0.0]), np.array([c, s])
    xi_p, eta_p = np.array([0.0, 1.0]), np.array([s, -c])
    phi_fit = 0.5 * (xi_p @ G @ xi - eta_p @ G @ eta)
    U_fit = fit[:, 0]
    V_fit = c * fit[:, 0] + s * fit[:, 1]
    return U_fit, V_fit, float(phi_fit), G


def full_stiffness(ops: Operators) -> sp.csc_matrix:
    """The unreduced stiffness (3n x 3n) of rigid-wall operators: ``B_N^T B_N + k_t B_T^T B_T``."""
    if ops.BW is not None:
        raise ValueError("full_stiffness is for rigid walls (kw=None)")
    return (ops.BN.T @ ops.BN + ops.scene.kt * (ops.BT.T @ ops.BT)).tocsc()


def repinned(ops: Operators, site: int):
    """``(P, K)``: the reduced map and stiffness with the null mode fixed by pinning ``Phi`` at
    ``site`` instead of the solver's first loaded site (a different choice of the same mode)."""
    n = ops.lat.n_sites
    old = ops.P[2 * n :, ops.n_trans :].tocsr()
    free = np.asarray(old.sum(axis=1)).ravel() > 0  # rotations the solver keeps free
    loaded_pin = np.flatnonzero(~free)
    old_pin = [p for p in loaded_pin if ops.loadable[(ops.lat.c1 == p) | (ops.lat.c2 == p)].any()]
    free[old_pin] = True
    if not free[site]:
        raise ValueError(f"site {site} has no loaded contact: its rotation is not part of the mode")
    free[site] = False
    Pt = ops.P[:, : ops.n_trans]
    cols = np.flatnonzero(free)
    Pr = sp.csc_matrix((np.ones(cols.size), (2 * n + cols, np.arange(cols.size))), shape=(3 * n, cols.size))
    P = sp.hstack([Pt, Pr]).tocsc()
    K = (P.T @ full_stiffness(ops) @ P).tocsc()
    return P, K
