"""Sparse operators of the linearized model: contact forces (eqs. (5)-(7)), the energy
(eqs. (8)-(10)) and its gradient, the wall constraints, and the reduced equilibrium system whose
solution is eqs. (11)-(13).

The full unknown vector is ``q = [U (n), V (n), Phi (n)]`` over the n sites. Contact forces
are linear in q and in the slips: ``N = B_N q`` and ``T = B_T q + sgn * Psi`` with
``sgn = -1`` on xi contacts (eq. (6)) and ``+1`` on eta contacts (eq. (7)).

Rigid walls are eliminated by a change of variables ``q = P q_r + theta w``: a wall particle
keeps its free coordinate along the wall (sliding) and its prescribed normal displacement
(``-theta i`` on the rotating xi-wall). ``Phi_00`` is pinned to remove the null rotation
mode ``Phi_{i+1,j} = Phi_{i,j+1} = -Phi_{ij}`` (it costs no energy, so pinning it changes no
force). Elastic walls (``scene.kw``) replace the constraint with a normal spring per wall
particle. Either way the equilibrium is ``K_r q_r = b0 + theta b1 + B_psi Psi``.

Fixed walls (``walls='fixed'``) prescribe the translation of every wall particle, so a contact
between two particles of the same wall is not a contact of the model (``prescribed_contacts``):
its rows of ``B_T`` are zero, so it carries ``N = 0`` and ``T = 0`` for ever, adds nothing to
the stiffness and never meets eq. (14)'s check.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .lattice import Lattice, make_lattice
from .scene import Scene


def contact_operators(lat: Lattice, alpha0_rad: float, angles: np.ndarray | None = None):
    """``B_N``, ``B_T`` (each ``nc x 3n``) and ``sgn`` so that N = B_N q (eq. (5)) and
    T = B_T q + sgn Psi (eqs. (6)-(7), 2a = 1, counter-clockwise Phi).

    ``angles``: each contact's line of centres turned by that small angle (radians, counter-
    clockwise) from the lattice's, as disks placed off their sites would have it; to first order
    the normal spring then also sees ``angle`` times the tangential displacement, and the
    tangential spring minus ``angle`` times the normal one."""
    n, nc = lat.n_sites, lat.n_contacts
    c, s = np.cos(alpha0_rad), np.sin(alpha0_rad)
    rows = np.arange(nc)
    eta = lat.is_eta
    U1, U2 = lat.c1, lat.c2
    V1, V2 = lat.c1 + n, lat.c2 + n
    P1, P2 = lat.c1 + 2 * n, lat.c2 + 2 * n
    # N_xi = dU, N_eta = dV
    col_hi = np.where(eta, V2, U2)
    col_lo = np.where(eta, V1, U1)
    BN = sp.csr_matrix(
        (np.r_[np.ones(nc), -np.ones(nc)], (np.r_[rows, rows], np.r_[col_hi, col_lo])), shape=(nc, 3 * n)
    )
    # T_xi = (dV - c dU)/s - (Phi1 + Phi2)/2 ;  T_eta = (dU - c dV)/s + (Phi1 + Phi2)/2
    a_hi = np.where(eta, U2, V2)  # the coordinate entering with 1/s
    a_lo = np.where(eta, U1, V1)
    b_hi = np.where(eta, V2, U2)  # the coordinate entering with -c/s
    b_lo = np.where(eta, V1, U1)
    ph = np.where(eta, 0.5, -0.5)
    data = np.r_[np.full(nc, 1 / s), np.full(nc, -1 / s), np.full(nc, -c / s), np.full(nc, c / s), ph, ph]
    r6 = np.tile(rows, 6)
    cols = np.r_[a_hi, a_lo, b_hi, b_lo, P1, P2]
    BT = sp.csr_matrix((data, (r6, cols)), shape=(nc, 3 * n))
    sgn = np.where(eta, 1.0, -1.0)
    if angles is not None:
        # the tangent of an eta contact is minus its normal turned by +90 degrees, of a xi contact plus
        turn = sp.diags(np.where(eta, -1.0, 1.0) * np.asarray(angles, float))
        r4 = np.tile(rows, 4)
        BTg = sp.csr_matrix((data[: 4 * nc], (r4, cols[: 4 * nc])), shape=(nc, 3 * n))  # translations only
        BN, BT = (BN + turn @ BTg).tocsr(), (BT - turn @ BN).tocsr()
    return BN, BT, sgn


def contact_stiffness(BN: sp.spmatrix, BT: sp.spmatrix, kt: float) -> sp.csc_matrix:
    """The contact springs' stiffness, the Hessian of eq. (10) in q: ``B_N^T B_N + k_t B_T^T B_T``
    (the lattice's and the periodic box's, linmodel.periodic)."""
    return (BN.T @ BN + kt * (BT.T @ BT)).tocsc()


def slip_load(BT: sp.spmatrix, sgn: np.ndarray, kt: float) -> sp.csc_matrix:
    """The equilibrium's right-hand side per unit slip: ``-dE/dq`` from ``T = B_T q + sgn Psi``
    at q = 0, ``-k_t B_T^T diag(sgn)`` (eqs. (11)-(13))."""
    return (-kt * (BT.T.tocsc() @ sp.diags(sgn))).tocsc()


def gravity_vector(lat: Lattice, scene: Scene) -> np.ndarray:
    """Gradient of the gravitational energy (eq. (9)): ``E_g = g_xi U + g_eta V`` per site."""
    n = lat.n_sites
    G = np.zeros(3 * n)
    G[:n] = scene.g_xi
    G[n : 2 * n] = scene.g_eta
    return G


def wall_operator(lat: Lattice, scene: Scene):
    """Normal displacement of every wall particle into its wall, ``B_W q + theta h1``.

    Rows: particles ``(i, 0)`` against the xi-wall (``xi_perp . disp``), then ``(0, j)``
    against the eta-wall (``eta_perp . disp``). ``h1`` is the rotating wall's outward motion per
    unit theta (``i`` or ``j``): the spring elongation is ``n . disp + theta i``.
    """
    n = lat.n_sites
    c, s = np.cos(scene.a0), np.sin(scene.a0)
    xw = lat.index[np.arange(lat.L), 0]
    ew = lat.index[0, np.arange(lat.L)]
    nw = 2 * lat.L
    rows = np.r_[np.arange(lat.L), np.arange(lat.L), lat.L + np.arange(lat.L), lat.L + np.arange(lat.L)]
    # xi_perp . disp = (V - c U)/s ; eta_perp . disp = (U - c V)/s
    cols = np.r_[xw + n, xw, ew, ew + n]
    data = np.r_[np.full(lat.L, 1 / s), np.full(lat.L, -c / s), np.full(lat.L, 1 / s), np.full(lat.L, -c / s)]
    BW = sp.csr_matrix((data, (rows, cols)), shape=(nw, 3 * n))
    h1 = np.zeros(nw)
    if scene.rotating == "xi":
        h1[: lat.L] = np.arange(lat.L)
    else:
        h1[lat.L :] = np.arange(lat.L)
    return BW, h1


def prescribed_contacts(lat: Lattice, scene: Scene) -> np.ndarray:
    """Mask of the contacts whose relative motion the walls prescribe: with ``walls='fixed'``
    the xi contacts ``(i,0)-(i+1,0)`` along the xi-wall and the eta contacts ``(0,j)-(0,j+1)``
    along the eta-wall; none with sliding or elastic walls.

    Why they are no contacts of the model: a fixed wall prescribes the translation of its
    particles (``rigid_wall_map``), so the normal spring of such a contact has ``N = dU = 0``
    (or ``dV = 0``) identically (eq. (5)), whatever the wall angle. Its Coulomb limit
    ``max(-mu N, 0)/k_t`` (eq. (14)) is then 0: a tangential spring there could hold no force, and
    the paper's loop would reset it to ``T = 0`` after every step, its slip following the
    rotations the wall leaves free. The limit ``dtheta -> 0`` of that loop is a contact without
    tangential spring: no ``k_t`` term in the stiffness, no Coulomb check, ``T = 0``, no slip.
    Keeping them (with ``N = 0``) instead would count as slip the relative motion that the wall
    imposes, and put the onset at theta = 0 on a contact that carries nothing.
    """
    if scene.walls != "fixed" or scene.kw is not None:
        return np.zeros(lat.n_contacts, bool)
    ci, cj = lat.contact_ij()
    return np.where(lat.is_eta, ci == 0, cj == 0)


def loaded_sites(lat: Lattice, loadable: np.ndarray) -> np.ndarray:
    """Sites with at least one ``loadable`` contact (the others feel no force from any spring)."""
    ends = np.r_[lat.c1, lat.c2][np.r_[loadable, loadable]]
    return np.bincount(ends, minlength=lat.n_sites) > 0


def rigid_wall_map(lat: Lattice, scene: Scene):
    """``P`` (3n x m), ``w`` (3n) and ``n_trans`` with ``q = P q_r + theta w`` for rigid walls.

    The first ``n_trans`` reduced unknowns are translations, the rest rotations (Phi_00
    pinned). On a wall, ``t`` is the coordinate along it and ``nrm`` the normal displacement:
    xi-wall ``U = t, V = cos a0 t + sin a0 nrm``; eta-wall ``V = t, U = cos a0 t + sin a0 nrm``,
    with ``nrm = -theta i`` (or ``-theta j``) on the rotating wall and 0 on the other.
    ``walls='fixed'`` also prescribes ``t = 0``: the particle's centre moves as the wall point it
    touches (to linear order, along the wall normal by ``-theta i``), its rotation stays free.
    Particle (0,0) touches the pivot, which does not move, so this rule never contradicts the
    other wall. The contacts along a fixed wall then carry no force (``prescribed_contacts``),
    which leaves the three corner particles (0,0), (L-1,0), (0,L-1) without any spring: their
    rotations are pinned at 0, and the null mode's pin moves to the first loaded site, (1,0).
    With elastic walls (``scene.kw``) no translation is constrained.
    """
    n = lat.n_sites
    c, s = np.cos(scene.a0), np.sin(scene.a0)
    rows, cols, vals = [], [], []
    w = np.zeros(3 * n)
    m = 0
    elastic = scene.kw is not None
    for site in range(n):
        i, j = int(lat.i[site]), int(lat.j[site])
        if elastic or (i >= 1 and j >= 1):
            rows += [site, site + n]
            cols += [m, m + 1]
            vals += [1.0, 1.0]
            m += 2
            continue
        if i == 0 and j == 0:
            continue  # touches both walls: U = V = 0 (the pivot's neighbour never moves)
        on_xi = j == 0
        t_idx, o_idx = (site, site + n) if on_xi else (site + n, site)
        if scene.walls == "sliding":
            rows += [t_idx, o_idx]
            cols += [m, m]
            vals += [1.0, c]
            m += 1
        if (on_xi and scene.rotating == "xi") or (not on_xi and scene.rotating == "eta"):
            w[o_idx] = -s * (i if on_xi else j)
    n_trans = m
    loaded = loaded_sites(lat, ~prescribed_contacts(lat, scene))
    pinned = ~loaded  # no spring turns them: their rotation is undetermined, shown as 0
    pinned[np.flatnonzero(loaded)[0]] = True  # the null mode's pin: Phi_00 unless (0,0) is unloaded
    for site in range(n):
        if pinned[site]:
            continue
        rows.append(2 * n + site)
        cols.append(m)
        vals.append(1.0)
        m += 1
    P = sp.csc_matrix((vals, (rows, cols)), shape=(3 * n, m))
    return P, w, n_trans


def null_mode(lat: Lattice) -> np.ndarray:
    """The zero-energy alternating rotation ``Phi_ij = (-1)^(i+j)`` (end of Sec. 2), normalized, in q."""
    n = lat.n_sites
    v = np.zeros(3 * n)
    v[2 * n :] = (-1.0) ** (lat.i + lat.j)
    return v / np.linalg.norm(v)


@dataclass
class Operators:
    """Everything linear about one scene, assembled once."""

    scene: Scene
    lat: Lattice
    BN: sp.csr_matrix
    BT: sp.csr_matrix
    sgn: np.ndarray
    G: np.ndarray
    P: sp.csc_matrix
    w: np.ndarray
    n_trans: int
    BW: sp.csr_matrix | None
    h1: np.ndarray | None
    K: sp.csc_matrix  # reduced stiffness K_r (SPD)
    b0: np.ndarray
    b1: np.ndarray
    Bpsi: sp.csc_matrix  # reduced right-hand side per unit Psi
    prescribed: np.ndarray  # contacts whose relative motion the walls prescribe (no force, no check)

    @property
    def loadable(self) -> np.ndarray:
        """Contacts the equilibrium can load: the ones eq. (14) is checked on."""
        return ~self.prescribed

    def expand(self, q_r: np.ndarray, theta: float) -> np.ndarray:
        """Full ``q`` from the reduced unknowns."""
        return self.P @ q_r + theta * self.w

    def rhs(self, theta: float, Psi: np.ndarray) -> np.ndarray:
        return self.b0 + theta * self.b1 + self.Bpsi @ Psi

    def forces(self, q: np.ndarray, Psi: np.ndarray):
        """``N`` (eq. (5)) and ``T`` (eqs. (6)-(7)) on every contact."""
        return self.BN @ q, self.BT @ q + self.sgn * Psi

    def wall_forces(self, q: np.ndarray, theta: float) -> np.ndarray | None:
        """Elastic wall reactions (normal, pushing into the lattice, in m g), or None if rigid."""
        if self.BW is None:
            return None
        return -self.scene.kw * (self.BW @ q + theta * self.h1)


def energy(ops: Operators, q: np.ndarray, Psi: np.ndarray, theta: float = 0.0) -> float:
    """Total energy E (eqs. (8)-(10)), plus the elastic-wall springs when ``scene.kw`` is set."""
    N, T = ops.forces(q, Psi)
    E = ops.G @ q + 0.5 * N @ N + 0.5 * ops.scene.kt * T @ T
    if ops.BW is not None:
        d = ops.BW @ q + theta * ops.h1
        E += 0.5 * ops.scene.kw * d @ d
    return float(E)


def energy_gradient(ops: Operators, q: np.ndarray, Psi: np.ndarray, theta: float = 0.0) -> np.ndarray:
    """dE/dq with the slips held fixed; its zero (on the free unknowns) is eqs. (11)-(13)."""
    N, T = ops.forces(q, Psi)
    g = ops.G + ops.BN.T @ N + ops.scene.kt * (ops.BT.T @ T)
    if ops.BW is not None:
        g = g + ops.scene.kw * (ops.BW.T @ (ops.BW @ q + theta * ops.h1))
    return g


def contact_angles(n_contacts: int, perturbation: float, seed: int) -> np.ndarray | None:
    """Each contact's line of centres turned by ``perturbation xi`` radians (xi standard normal,
    from ``seed``), or None for the paper's perfect lattice: the model's physically equivalent
    variants (a DEM's disks sit off their sites by their overlaps)."""
    if not perturbation:
        return None
    return perturbation * np.random.default_rng(seed).standard_normal(n_contacts)


def build_operators(scene: Scene, angles: np.ndarray | None = None) -> Operators:
    """Assemble the lattice, contact operators and the reduced system for ``scene`` (``angles``:
    ``contact_angles``; None for the paper's perfect lattice)."""
    lat = make_lattice(scene.L)
    BN, BT, sgn = contact_operators(lat, scene.a0, angles)
    prescribed = prescribed_contacts(lat, scene)
    if prescribed.any():
        BT = (sp.diags((~prescribed).astype(float)) @ BT).tocsr()
        BT.eliminate_zeros()
    G = gravity_vector(lat, scene)
    P, w, n_trans = rigid_wall_map(lat, scene)
    Kfull = contact_stiffness(BN, BT, scene.kt)
    BW = h1 = None
    if scene.kw is not None:
        BW, h1 = wall_operator(lat, scene)
        Kfull = (Kfull + scene.kw * (BW.T @ BW)).tocsc()
    PT = P.T.tocsr()
    K = (PT @ Kfull @ P).tocsc()
    K.sum_duplicates()
    b0 = -(PT @ G)
    b1 = -(PT @ (Kfull @ w))
    if BW is not None:
        b1 = b1 - scene.kw * (PT @ (BW.T @ h1))
    Bpsi = (PT @ slip_load(BT, sgn, scene.kt)).tocsc()
    return Operators(scene, lat, BN, BT, sgn, G, P, w, n_trans, BW, h1, K, b0, b1, Bpsi, prescribed)
