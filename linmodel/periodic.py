"""The full model's lattice on a torus, for Sec. 4's critical state (eq. (30)) away from every wall.

One job: the full model's equilibrium (eqs. (11)-(13)) and contact forces (eqs. (5)-(7)) on a
doubly periodic patch of the rhombic lattice, under a uniform base state of contact forces. The
patch has the scene's contacts (the four neighbours, xi and eta), its ``alpha0``, ``k_n = 1`` and
``k_t``, rotations ``Phi``; the contact operators are ``linmodel.operators.contact_operators`` and
the stiffness ``contact_stiffness`` / ``slip_load``, the same functions ``build_operators`` uses.
Nothing of the long-wavelength or small-``k_t`` expansion of Sec. 4 enters.

Periods: ``(n_i, 0)`` and ``(shift, n_j)`` in ``(i, j)``; the eta contact above the top row joins
``(i, n_j - 1)`` to ``(i - shift, 0)``. A sheared torus lets a band of ``zeta = i - beta h' j``
(``h'`` of eq. (21)) close on itself with ``beta = shift / (h' n_j)`` at any box height.

Why the base state is a set of constant contact forces: Sec. 4's critical state is uniform (every
eta contact at its Coulomb limit, the slip uniform), which on the lattice is a uniform strain, not
a periodic displacement. The model is linear, so it enters every force as a constant: ``N = N_b +
B_N q``, ``T = T_b + B_T q + sgn Psi``, with ``q`` and ``Psi`` the periodic deviation from it. A
uniform set of forces is in equilibrium on the torus when ``T_xi = T_eta`` (each site's two xi and
two eta contacts then cancel in force, and in torque); ``periodic_operators`` checks it.

The object quacks like ``linmodel.operators.Operators`` where ``linmodel.stepping.step_at`` reads
it (``rhs``, ``expand``, ``forces``, ``sgn``, ``scene``, ``lat``), so the full model's own loop step
(equilibrium, eq. (14)'s check and update) runs on it unchanged; there is no wall, so theta is held.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .coulomb import coulomb_limit
from .lattice import Lattice
from .operators import contact_operators, contact_stiffness, slip_load
from .scene import Scene


def periodic_lattice(n_i: int, n_j: int, shift: int = 0) -> Lattice:
    """Sites ``(i, j)``, ``0 <= i < n_i``, ``0 <= j < n_j``, and their ``2 n_i n_j`` contacts on the
    torus of periods ``(n_i, 0)`` and ``(shift, n_j)``: xi contacts first, then eta contacts, each
    named after its lower site as in ``linmodel.lattice`` (``L`` is 0: a torus has no side)."""
    if n_i < 3 or n_j < 3:
        raise ValueError(f"the torus needs n_i, n_j >= 3 (distinct neighbours), got {n_i}, {n_j}")
    jj, ii = np.meshgrid(np.arange(n_j), np.arange(n_i), indexing="ij")
    i, j = ii.ravel().astype(np.int64), jj.ravel().astype(np.int64)
    index = (j * n_i + i).reshape(n_j, n_i).T  # index[i, j]
    up_i = np.where(j + 1 < n_j, i, (i - shift) % n_i)
    up_j = (j + 1) % n_j
    c1 = np.r_[index[i, j], index[i, j]]
    c2 = np.r_[index[(i + 1) % n_i, j], index[up_i, up_j]]
    is_eta = np.r_[np.zeros(i.size, bool), np.ones(i.size, bool)]
    return Lattice(L=0, i=i, j=j, index=index, c1=c1, c2=c2, is_eta=is_eta)


@dataclass
class PeriodicOperators:
    """The torus' operators: full ``q = [U, V, Phi]``, ``q = P x`` with the null modes pinned."""

    scene: Scene
    lat: Lattice
    shift: int
    BN: sp.csr_matrix
    BT: sp.csr_matrix
    sgn: np.ndarray
    P: sp.csc_matrix
    K: sp.csc_matrix  # P^T (contact stiffness) P, SPD
    Bpsi: sp.csc_matrix  # P^T slip_load
    N_b: np.ndarray  # the base state's contact forces
    T_b: np.ndarray
    null_rotation: bool  # whether the alternating rotation (end of Sec. 2) is a mode of this torus

    @property
    def loadable(self) -> np.ndarray:
        return np.ones(self.lat.n_contacts, bool)

    @property
    def prescribed(self) -> np.ndarray:
        return np.zeros(self.lat.n_contacts, bool)

    def rhs(self, theta: float, Psi: np.ndarray) -> np.ndarray:
        """No wall on a torus: theta moves nothing, the slips are the only load."""
        return self.Bpsi @ Psi

    def expand(self, x: np.ndarray, theta: float) -> np.ndarray:
        return self.P @ x

    def forces(self, q: np.ndarray, Psi: np.ndarray):
        """``N`` (eq. (5)) and ``T`` (eqs. (6)-(7)) on the base state."""
        return self.N_b + self.BN @ q, self.T_b + self.BT @ q + self.sgn * Psi


def critical_base(lat: Lattice, scene: Scene, N_eta: float = -1.0, N_xi: float | None = None):
    """The uniform critical state as contact forces: every eta contact at its Coulomb limit
    (eq. (14) with equality) on the paper's branch ``T_eta < 0`` (eq. (25): the opening wall
    shears the eta contacts that way), ``T_xi = T_eta`` (torque balance), xi contacts under
    ``N_xi`` (default ``N_eta g_xi / g_eta``, the ratio of the paper's ``N^0 = -g depth``), which
    keeps them inside their limit as long as ``|N_xi| >= |N_eta|``."""
    if N_xi is None:
        N_xi = N_eta * scene.g_xi / scene.g_eta
    N_b = np.where(lat.is_eta, N_eta, N_xi).astype(float)
    T0 = -float(coulomb_limit(np.array([N_eta]), scene.mu, scene.kt)[0])
    return N_b, np.full(lat.n_contacts, T0)


def periodic_operators(scene: Scene, n_i: int, n_j: int, shift: int = 0, N_eta: float = -1.0,
                       N_xi: float | None = None) -> PeriodicOperators:
    """The torus of ``periodic_lattice`` with ``scene``'s ``alpha0``, ``k_t``, ``mu`` (its L,
    walls and gravity play no part) in the critical state of ``critical_base``."""
    lat = periodic_lattice(n_i, n_j, shift)
    n = lat.n_sites
    BN, BT, sgn = contact_operators(lat, scene.a0)
    Kfull = contact_stiffness(BN, BT, scene.kt)
    N_b, T_b = critical_base(lat, scene, N_eta, N_xi)
    # the base state must be an equilibrium of the full model (no force, no torque on any site)
    g = BN.T @ N_b + scene.kt * (BT.T @ T_b)
    if np.abs(g).max() > 1e-12 * max(1.0, np.abs(T_b).max()):
        raise ValueError("the uniform base state is not in equilibrium on the torus")
    alt = np.zeros(3 * n)
    alt[2 * n:] = (-1.0) ** (lat.i + lat.j)
    null_rotation = bool(np.abs(Kfull @ alt).max() < 1e-12)
    # the two uniform translations always cost nothing; pin them (and the alternating rotation if
    # the torus has it) at site 0: pinning a coordinate that is no null mode would be a false constraint
    pinned = [0, n] + ([2 * n] if null_rotation else [])
    free = np.setdiff1d(np.arange(3 * n), pinned)
    P = sp.csc_matrix((np.ones(free.size), (free, np.arange(free.size))), shape=(3 * n, free.size))
    K = (P.T @ Kfull @ P).tocsc()
    Bpsi = (P.T @ slip_load(BT, sgn, scene.kt)).tocsc()
    return PeriodicOperators(scene, lat, int(shift), BN.tocsr(), BT.tocsr(), sgn, P, K, Bpsi, N_b, T_b, null_rotation)
