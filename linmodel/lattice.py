"""The rhombic lattice: sites ``(i, j)`` with ``i + j <= L - 1`` and their xi / eta contacts.

Site numbering is row-major in ``j`` then ``i``. Contacts are numbered xi contacts first
(``(i,j)-(i+1,j)``), then eta contacts (``(i,j)-(i,j+1)``); each contact is labelled by its
lower site ``(i, j)``. The diagonal pair ``(i+1,j)-(i,j+1)`` is not a contact (paper, Sec. 3).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Lattice:
    L: int
    i: np.ndarray  # site -> i
    j: np.ndarray  # site -> j
    index: np.ndarray  # (L, L) -> site number, -1 outside the triangle
    c1: np.ndarray  # contact -> lower site
    c2: np.ndarray  # contact -> upper site
    is_eta: np.ndarray  # contact -> bool (False: xi contact)

    @property
    def n_sites(self) -> int:
        return self.i.size

    @property
    def n_contacts(self) -> int:
        return self.c1.size

    @property
    def n_xi(self) -> int:
        return int((~self.is_eta).sum())

    def contact_ij(self):
        """Lower-site indices ``(i, j)`` of every contact."""
        return self.i[self.c1], self.j[self.c1]

    def depth(self):
        """Depth of each contact's lower site below the free surface, ``L - 1 - i - j``."""
        ci, cj = self.contact_ij()
        return self.L - 1 - ci - cj

    def contact_id(self, i: int, j: int, direction: str) -> int:
        """Contact number of the ``direction`` ('xi' or 'eta') contact whose lower site is (i, j)."""
        if direction not in ("xi", "eta"):
            raise ValueError(f"direction must be 'xi' or 'eta', got {direction!r}")
        s = self.index[i, j] if 0 <= i < self.L and 0 <= j < self.L else -1
        hit = np.nonzero((self.c1 == s) & (self.is_eta == (direction == "eta")))[0] if s >= 0 else []
        if len(hit) != 1:
            raise ValueError(f"no {direction} contact with lower site ({i}, {j}) at L = {self.L}")
        return int(hit[0])


def make_lattice(L: int) -> Lattice:
    """Sites and the ``L (L - 1)`` nearest-neighbour contacts of the triangle of side L."""
    jj, ii = np.meshgrid(np.arange(L), np.arange(L), indexing="ij")
    mask = ii + jj <= L - 1
    i = ii[mask].astype(np.int64)
    j = jj[mask].astype(np.int64)
    index = -np.ones((L, L), dtype=np.int64)
    index[i, j] = np.arange(i.size)
    xi_low = np.nonzero(i + j + 1 <= L - 1)[0]
    c1 = np.concatenate([xi_low, xi_low])
    c2 = np.concatenate([index[i[xi_low] + 1, j[xi_low]], index[i[xi_low], j[xi_low] + 1]])
    is_eta = np.concatenate([np.zeros(xi_low.size, bool), np.ones(xi_low.size, bool)])
    return Lattice(L=L, i=i, j=j, index=index, c1=c1, c2=c2, is_eta=is_eta)


def site_positions(lat: Lattice, alpha0_rad: float) -> np.ndarray:
    """Reference Cartesian centres ``x_ij = i xi + j eta`` (units of 2a), shape (n, 2)."""
    c, s = np.cos(alpha0_rad), np.sin(alpha0_rad)
    return np.column_stack([lat.i + c * lat.j, s * lat.j]).astype(float)


def contact_midpoints(lat: Lattice, alpha0_rad: float) -> np.ndarray:
    """Reference contact points (midpoints of the two centres), shape (nc, 2)."""
    x = site_positions(lat, alpha0_rad)
    return 0.5 * (x[lat.c1] + x[lat.c2])


def cartesian_displacement(U: np.ndarray, V: np.ndarray, alpha0_rad: float) -> np.ndarray:
    """Cartesian displacement ``(dx, dy)`` from the oblique components ``U = xi . d``,
    ``V = eta . d`` (eq. (1)), shape (n, 2)."""
    c, s = np.cos(alpha0_rad), np.sin(alpha0_rad)
    U, V = np.asarray(U, float), np.asarray(V, float)
    return np.column_stack([U, (V - c * U) / s])


def oblique_components(d: np.ndarray, alpha0_rad: float):
    """``(U, V) = (xi . d, eta . d)`` of Cartesian displacements ``d`` (n, 2) (eq. (1))."""
    d = np.asarray(d, float)
    return d[:, 0], np.cos(alpha0_rad) * d[:, 0] + np.sin(alpha0_rad) * d[:, 1]
