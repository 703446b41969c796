"""The lattice, its contacts and gravity written out from the geometry, for the tests only.

Nothing here imports linmodel: every vector and every relative displacement is computed from
the picture (disks of diameter 1 at ``x_ij = i xi + j eta``, contact points on the line of
centres, material points carried by each disk's translation and rotation), so a test that
holds the model's operators against these functions checks them against something they were
not derived from.
"""
from __future__ import annotations

import numpy as np


def rot90(v):
    """``v`` turned counter-clockwise by 90 degrees (the velocity of a unit rotation)."""
    v = np.asarray(v, float)
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def rotation(angle):
    """Rotation matrices (counter-clockwise) for an array of angles, shape (..., 2, 2)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


class Geometry:
    """Unit vectors, sites and contacts of the triangle of side L at opening angle alpha0."""

    def __init__(self, L, alpha0_deg):
        self.L = L
        self.a0 = np.radians(alpha0_deg)
        self.xi = np.array([1.0, 0.0])
        self.eta = np.array([np.cos(self.a0), np.sin(self.a0)])
        # inward wall normals: xi turned +90 degrees points into the V, eta turned -90 degrees too
        self.xi_perp = rot90(self.xi)
        self.eta_perp = -rot90(self.eta)
        sites = [(i, j) for j in range(L) for i in range(L) if i + j <= L - 1]
        self.sites = sites
        self.site_of = {s: k for k, s in enumerate(sites)}
        self.pos = np.array([i * self.xi + j * self.eta for i, j in sites])
        contacts = []  # (lower site, upper site, direction): xi contacts first, then eta
        for d, (di, dj) in (("xi", (1, 0)), ("eta", (0, 1))):
            for (i, j) in sites:
                up = (i + di, j + dj)
                if up in self.site_of:
                    contacts.append((self.site_of[(i, j)], self.site_of[up], d))
        self.contacts = contacts
        self.lower = np.array([c[0] for c in contacts])
        self.upper = np.array([c[1] for c in contacts])
        self.is_eta = np.array([c[2] == "eta" for c in contacts])

    @property
    def n(self):
        return len(self.sites)

    def contact_ij(self):
        ij = np.array(self.sites)
        return ij[self.lower, 0], ij[self.lower, 1]

    def direction(self):
        """Unit vector from the lower to the upper centre of every contact, (nc, 2)."""
        return np.where(self.is_eta[:, None], self.eta, self.xi)

    def tangent(self):
        """The direction ``T`` is measured along: xi_perp on xi contacts, eta_perp on eta ones."""
        return np.where(self.is_eta[:, None], self.eta_perp, self.xi_perp)

    # --- displacements ---------------------------------------------------------------------
    def oblique(self, u):
        """Model components ``U = xi . u``, ``V = eta . u`` of Cartesian displacements (n, 2)."""
        return u @ self.xi, u @ self.eta

    def cartesian(self, U, V):
        """Cartesian displacement with ``xi . u = U`` and ``eta . u = V``: a 2x2 solve per site."""
        A = np.array([self.xi, self.eta])
        return np.linalg.solve(A, np.array([U, V])).T

    def q_of(self, u, phi):
        """The model's unknown vector ``[U, V, Phi]`` from Cartesian displacements and rotations."""
        U, V = self.oblique(u)
        return np.concatenate([U, V, phi])

    def relative_contact_displacement(self, u, phi, exact_rotation=False):
        """Displacement of the upper disk's material contact point relative to the lower one's.

        The contact point is the midpoint of the centres. Each disk carries its copy of that
        point by its translation ``u`` and rotation ``phi`` about its own centre; linearized
        (``phi`` times the lever arm turned by 90 degrees) unless ``exact_rotation``."""
        d = self.direction()
        lo, up = self.lower, self.upper
        arm_lo, arm_up = 0.5 * d, -0.5 * d  # centre -> contact point, radius 1/2
        if exact_rotation:
            move_lo = np.einsum("kab,kb->ka", rotation(phi[lo]), arm_lo) - arm_lo
            move_up = np.einsum("kab,kb->ka", rotation(phi[up]), arm_up) - arm_up
        else:
            move_lo = phi[lo][:, None] * rot90(arm_lo)
            move_up = phi[up][:, None] * rot90(arm_up)
        return (u[up] + move_up) - (u[lo] + move_lo)

    def normal_and_tangential(self, u, phi, exact_rotation=False):
        """Normal (along the line of centres, positive when the disks separate) and tangential
        (along xi_perp / eta_perp) relative displacement of every contact."""
        D = self.relative_contact_displacement(u, phi, exact_rotation)
        return np.einsum("ka,ka->k", D, self.direction()), np.einsum("ka,ka->k", D, self.tangent())


def sgn_paper(is_eta):
    """How the slip enters T in the paper: ``T_xi = ... - Psi_xi`` (eq. (6)), ``T_eta = ... + Psi_eta`` (eq. (7))."""
    return np.where(is_eta, 1.0, -1.0)


def gravity_cartesian(alpha0_deg, phig_deg):
    """Unit gravity in the frame xi = (1, 0). The V's bisector is at alpha0/2 from xi; 'up' (minus
    gravity) is the bisector turned by phi_g, counter-clockwise positive. That sign is the one the
    paper fixes by its remark that phi_g < 0 means g_eta < g_xi (tests check the remark holds)."""
    up = np.radians(alpha0_deg / 2 + phig_deg)
    return -np.array([np.cos(up), np.sin(up)])


def gravity_oblique(alpha0_deg, phig_deg):
    """``(g_xi, g_eta)`` with ``g = -g_xi xi - g_eta eta``, from the Cartesian vector by a 2x2 solve."""
    a0 = np.radians(alpha0_deg)
    A = np.column_stack([[1.0, 0.0], [np.cos(a0), np.sin(a0)]])
    g_xi, g_eta = np.linalg.solve(A, -gravity_cartesian(alpha0_deg, phig_deg))
    return float(g_xi), float(g_eta)
