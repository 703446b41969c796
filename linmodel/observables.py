"""Observables of a state: particle stress, friction angle phi_c, tables in the paper's names."""
from __future__ import annotations

import numpy as np
import pandas as pd

from .equilibrium import wall_reactions
from .lattice import contact_midpoints, site_positions
from .operators import loaded_sites


def project_null_mode(ops, q: np.ndarray) -> np.ndarray:
    """q with the zero-energy alternating rotation removed from Phi (sum (-1)^(i+j) Phi = 0).

    The solver pins Phi_00; which member of the null family is shown is a convention, and the
    orthogonal one is the mirror-symmetric, pin-independent choice. No force changes.
    """
    lat = ops.lat
    n = lat.n_sites
    # a site with no loadable contact (a corner of two fixed walls) feels no torque: its rotation
    # is undetermined and shown as 0; the null mode lives on the other sites
    loaded = loaded_sites(lat, ops.loadable)
    v = (-1.0) ** (lat.i + lat.j) * loaded
    q = q.copy()
    q[2 * n :] -= (q[2 * n :] @ v) / (v @ v) * v
    q[2 * n :][~loaded] = 0.0
    return q


def particle_stress(ops, N: np.ndarray, T: np.ndarray, q=None, theta=0.0) -> np.ndarray:
    """Stress tensor per site, ``sigma = sum_c f_c (x) r_c`` (Sec. 3, with the printed index
    misprints corrected as in the conventions note): each contact contributes its force on the
    particle times the branch vector to the contact point (length 1/2); wall reactions count as
    contacts at ``-xi_perp / 2`` and ``-eta_perp / 2``. Shape (n, 2, 2), compression negative."""
    lat, sc = ops.lat, ops.scene
    n = lat.n_sites
    xi, eta, xp, ep = map(np.array, (sc.xi, sc.eta, sc.xi_perp, sc.eta_perp))
    dirn = np.where(lat.is_eta[:, None], eta, xi)
    perp = np.where(lat.is_eta[:, None], ep, xp)
    f = N[:, None] * dirn + sc.kt * T[:, None] * perp  # force on the lower site
    S = np.zeros((n, 2, 2))
    contrib = np.einsum("ca,cb->cab", f, 0.5 * dirn)
    np.add.at(S, lat.c1, contrib)  # lower site: force f at +dir/2
    np.add.at(S, lat.c2, contrib)  # upper site: force -f at -dir/2
    Rx, Re = wall_reactions(ops, N, T, q=q, theta=theta)
    L = lat.L
    xw, ew = lat.index[np.arange(L), 0], lat.index[0, np.arange(L)]
    S[xw] += Rx[:, None, None] * np.einsum("a,b->ab", xp, -0.5 * xp)
    S[ew] += Re[:, None, None] * np.einsum("a,b->ab", ep, -0.5 * ep)
    return S


def friction_angle(S: np.ndarray) -> np.ndarray:
    """``phi_c`` in degrees from the symmetric part: ``cos phi_c = 2 sqrt(det s) / |tr s|``.
    90 degrees where one principal stress is tensile (det s < 0)."""
    s = 0.5 * (S + np.swapaxes(S, 1, 2))
    det = s[:, 0, 0] * s[:, 1, 1] - s[:, 0, 1] ** 2
    tr = np.abs(s[:, 0, 0] + s[:, 1, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.where(det > 0, 2 * np.sqrt(np.maximum(det, 0)) / tr, 0.0)
    return np.degrees(np.arccos(np.clip(c, 0.0, 1.0)))


def contact_table(ops, N, T, Psi, Psi0, slipped) -> pd.DataFrame:
    """One row per contact: its lower site, direction, reference contact point ``x, y`` (2a),
    N, T (eqs. (5)-(7)), Psi, Psi0, slipped in the last step, tension (N > 0); ``prescribed`` marks
    the contacts along a fixed wall, which carry no force and no slip
    (``linmodel.operators.prescribed_contacts``): leave them out of measures."""
    lat = ops.lat
    ci, cj = lat.contact_ij()
    xy = contact_midpoints(lat, ops.scene.a0)
    return pd.DataFrame({
        "i": ci, "j": cj, "dir": np.where(lat.is_eta, "eta", "xi"), "x": xy[:, 0], "y": xy[:, 1],
        "N": N, "T": T, "Psi": Psi, "Psi0": Psi0,
        "slipped": np.asarray(slipped, bool), "tension": N > 0,
        "prescribed": ops.prescribed,
    })


def site_table(ops, q, N, T, theta, stress: bool = True) -> pd.DataFrame:
    lat = ops.lat
    n = lat.n_sites
    qp = project_null_mode(ops, q)
    xy = site_positions(lat, ops.scene.a0)
    df = pd.DataFrame({"i": lat.i, "j": lat.j, "x": xy[:, 0], "y": xy[:, 1],
                       "U": qp[:n], "V": qp[n : 2 * n], "Phi": qp[2 * n :]})
    if stress:
        S = particle_stress(ops, N, T, q=q, theta=theta)
        df["sigma_xx"], df["sigma_xy"] = S[:, 0, 0], S[:, 0, 1]
        df["sigma_yx"], df["sigma_yy"] = S[:, 1, 0], S[:, 1, 1]
        df["phi_c"] = friction_angle(S)
    return df
