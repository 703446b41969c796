"""The initial state and the linear response before any slip (paper, Sec. 3 and 4).

At theta = 0 the paper chooses ``Psi^0`` so that every tangential force vanishes; the
tangential springs then exert nothing, so ``(U^0, V^0)`` is the *frictionless* equilibrium
under gravity (normal springs only) and ``Phi^0 = 0``. Until the first contact breaks, the
slips stay at ``Psi^0`` and the state is linear in theta: ``q = q^0 + theta q^1``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .operators import Operators


@dataclass(frozen=True)
class InitialState:
    q0: np.ndarray  # full (U, V, Phi) at theta = 0
    Psi0: np.ndarray  # slips that make every T vanish
    N0: np.ndarray
    T0: np.ndarray  # zero to round-off


def frictionless_equilibrium(ops: Operators) -> np.ndarray:
    """Full q of the normal-spring equilibrium at theta = 0 (Phi = 0): ``dE/dU = dE/dV = 0``
    with ``k_t = 0`` (eqs. (11)-(12) without their T terms)."""
    Pt = ops.P[:, : ops.n_trans]
    Kn = ops.BN.T @ ops.BN
    if ops.BW is not None:
        Kn = Kn + ops.scene.kw * (ops.BW.T @ ops.BW)
    Kt = (Pt.T @ Kn @ Pt).tocsc()
    qt = spla.splu(Kt).solve(-(Pt.T @ ops.G))
    return Pt @ qt


def initial_state(ops: Operators) -> InitialState:
    """eqs. (6)-(7) solved for ``Psi^0`` such that ``T^0 = 0`` on every contact."""
    q0 = frictionless_equilibrium(ops)
    N0 = ops.BN @ q0
    Psi0 = -ops.sgn * (ops.BT @ q0)  # T = B_T q + sgn Psi = 0, and sgn = 1/sgn
    T0 = ops.BT @ q0 + ops.sgn * Psi0
    return InitialState(q0=q0, Psi0=Psi0, N0=N0, T0=T0)


def linear_response(ops: Operators, solve) -> np.ndarray:
    """Full q per unit theta with the slips held fixed: ``K_r q1_r = b1``, ``q1 = P q1_r + w``."""
    return ops.expand(solve(ops.b1), 1.0)


def site_force_operator(ops: Operators) -> sp.csr_matrix:
    """Sparse map from ``[N, T]`` to the Cartesian contact force on each site, ``(2n,)`` as
    ``[Fx (n), Fy (n)]``. The force of contact (i,j)-(i+1,j) on its lower site is
    ``N xi + k_t T xi_perp`` (eq. (3); eq. (4) for eta contacts); the upper site gets the opposite."""
    lat, sc = ops.lat, ops.scene
    n, nc = lat.n_sites, lat.n_contacts
    xi, eta, xp, ep = map(np.array, (sc.xi, sc.eta, sc.xi_perp, sc.eta_perp))
    dirn = np.where(lat.is_eta[:, None], eta, xi)  # normal direction per contact
    perp = np.where(lat.is_eta[:, None], ep, xp) * sc.kt
    rows, cols, vals = [], [], []
    for comp in (0, 1):
        for site, sign in ((lat.c1, 1.0), (lat.c2, -1.0)):
            rows += [site + comp * n, site + comp * n]
            cols += [np.arange(nc), nc + np.arange(nc)]
            vals += [sign * dirn[:, comp], sign * perp[:, comp]]
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(2 * n, 2 * nc))


def wall_reactions(ops: Operators, N: np.ndarray, T: np.ndarray, q: np.ndarray | None = None,
                   theta: float = 0.0, A: sp.csr_matrix | None = None):
    """Normal wall reactions (in m g, positive pushing into the lattice) on the wall rows.

    Rigid walls: from each wall particle's force balance, ``R = -(F_contacts + m g)``
    resolved on the wall normal (particle (0,0) touches both walls: a 2x2 split).
    Elastic walls: the spring forces. Returns ``(R_xi[i], R_eta[j])`` for i, j = 0..L-1.
    """
    lat, sc = ops.lat, ops.scene
    L, n = lat.L, lat.n_sites
    if sc.kw is not None and q is not None:
        R = ops.wall_forces(q, theta)
        return R[:L], R[L:]
    A = site_force_operator(ops) if A is None else A
    F = A @ np.concatenate([N, T])
    gx, gy = sc.gravity
    Fx, Fy = F[:n] + gx, F[n:] + gy
    xp, ep = np.array(sc.xi_perp), np.array(sc.eta_perp)
    xw = lat.index[np.arange(L), 0]
    ew = lat.index[0, np.arange(L)]
    Rx = -(Fx[xw] * xp[0] + Fy[xw] * xp[1])
    Re = -(Fx[ew] * ep[0] + Fy[ew] * ep[1])
    # (0,0): -F = R_x xp + R_e ep
    M = np.column_stack([xp, ep])
    r = np.linalg.solve(M, -np.array([Fx[0], Fy[0]]))
    Rx[0], Re[0] = r
    return Rx, Re


def wall_torque(ops: Operators, Rx: np.ndarray, Re: np.ndarray) -> float:
    """Torque of the reactions on the rotating wall about its pivot (the foot of particle
    (0,0)), in units of ``m g 2a``: ``sum_i i R_i``; it resists the opening."""
    idx = np.arange(ops.lat.L)
    R = Rx if ops.scene.rotating == "xi" else Re
    return float(idx @ R)
