"""Sec. 4's reduced equations (eqs. (22)-(25)) and their long-wavelength form (eq. (27)) on the
scene's triangle: the grid, the operators of eq. (23), the assembled system and the slip update.
The loop that drives them is ``linmodel.reduced.solver``.

Variables (paper, eqs. (21) and (26)): the lattice in ``i``, ``eta' = sqrt(k_t/2) eta / sin a0``
continuous, ``v' = v / sin a0`` (v the change of V), the rotation ``phi`` and the slip change
``psi_eta = Psi_eta - Psi_eta^0``, ``mu' = sqrt(2/k_t) mu``, ``N'^0 = (2 mu / k_t) N^0_eta``.
The wall angle ``theta`` and ``psi_eta`` are the full model's own (to lowest order the wall
row moves by ``v'_i(0) = -theta i`` and ``psi_eta``, ``phi`` are not rescaled by eq. (21)), so a
reduced run and a full run at the same theta compare field by field without conversion; ``V``
is ``sin a0 v'``, a lattice step ``j -> j + 1`` is ``h' = sqrt(k_t/2)/sin a0`` in eta', and the
full normal force is ``N_eta = N^0_eta + sqrt(k_t/2) d v'/d eta'``.

Discretization. eta' is cut into steps ``d = h'/r`` (``refine = r`` odd; ``r = 1`` is the
lattice's own j grid). Each column ``i`` holds nodes ``m = 0..M_i``; ``v'`` and ``phi`` live on
nodes, the eta contacts (and ``psi_eta``, ``N'^0``, the Coulomb check) between nodes ``m`` and
``m + 1``, the xi contacts between ``(i, m)`` and ``(i + 1, m)`` where both exist. The equations
are the stationarity of the reduced energy (``E / k_t`` to lowest order)

    E' = sum_eta d [ (dv'/deta')^2 / 4 + T_eta^2 / 2 ] + sum_xi d T_xi^2 / 2,
    T_xi = v'_{i+1} - v'_i - (phi_i + phi_{i+1}) / 2      (eq. (15)),
    T_eta = (phi_m + phi_{m+1}) / 2 + psi_eta             (eq. (16)),

whose bulk equations are eq. (19) (torque: ``2 I_i phi = d_i v' - psi``, eq. (22)) and eq. (18)
(``(d_eta'^2 I_i + d_{i-} d_{i+}) v' = -d_i psi``, eq. (24)) -- the tests check the assembled
solution against eqs. (22) and (24) written with ``I_i`` and ``I_i^{-1}`` -- and whose boundaries
are the lattice's: a missing contact is a missing term.

Boundary conditions (the paper gives the two in eta; the triangle needs all four):

* xi-wall ``eta' = 0``: ``v'_i = -theta i`` (the paper's; ``phi`` free).
* free surface ``i + j = L - 1``: column i's top particle sits at ``j_top = L - 1 - i`` and its
  eta contact above is missing, so the column is free (``d v'/d eta' = 0``) at
  ``eta'_s(i) = h' (j_top + 1/2)``: every node carries a cell of height d, and the top cell ends
  half a lattice step above the top particle, where the load ``N^0_eta`` of eq. (4) vanishes
  (``N^0 = -g_eta (L - 1 - i - j)`` at the lattice contact ``(i, j)``). In eta' the surface is
  a staircase of slope ``-h'`` per column: its risers are free too (no xi contact to a column
  that ends lower), which in the long-wavelength limit is a zero normal flux on the slanted
  line, not ``d v'/d eta' = 0`` on a flat one.
* eta-wall ``i = 0``: ``v'_0 = 0``, the paper's uniform shear ``v' = -theta i`` continued to the
  column against the wall (the paper names no condition there).

These are the exact lowest-order conditions of the full model with ``walls='fixed'`` (a wall
particle moves with its wall point: row 0 has ``U = 0``, column 0 ``U = V = 0``). With the
paper's frictionless walls (``walls='sliding'``) they are not: row 0 slides along the rotating
wall, compressed by the shear forces of the eta contacts above it, which accumulate along the
row (``U_i0 ~ k_t theta i^2``), so ``v'_i(0) = -theta i + cos a0 U_i0 / sin a0``; column 0 slides
along its wall and the stiff xi rows follow it. Both are O(1) in ``v'`` when ``L ~ 1/eps``
(measured in docs/reduced_model.md); the reduced model keeps the paper's conditions for either
wall type, and the checks say which scene they are run on.

Coulomb (eq. (25) before eliminating phi, i.e. eq. (20) in primed variables):
``|2 T_eta| <= C' = -(N'^0 + mu' dv'/deta')``; where broken, ``psi_eta`` changes with ``v'``,
``phi`` held (the full loop holds U, V, Phi) so that ``2 T_eta = sign(T_eta) max(C', 0)``. The
paper writes the branch ``T_eta < 0`` (eq. (25)); the other sign and tension (``C' < 0``) follow
eq. (14) as in the full model, and are counted.

Long-wavelength form (``form='eq27'``): ``I_i -> 1``, phi eliminated,
``Delta v' = -d_xi psi`` (energy ``sum d [ (dv'/deta')^2 + (d_xi v' + psi)^2 ] / 2``, psi moved
to the xi links by averaging its four neighbours) and ``N'^0 + nu . E' <= psi`` with
``E' = -(d_xi v', d_eta' v')``, ``nu = (1, -mu')``; the update keeps ``v'`` (the potential)
and sets the equality, so it changes psi by the whole violation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..equilibrium import initial_state
from ..memory import check_memory, estimate_bytes, factorization_bytes
from ..operators import build_operators
from ..scene import Scene, SceneError

FORMS = ("eq24", "eq27")
N0_SOURCES = ("full", "paper")


# ---------------------------------------------------------------------------- eq. (23)
def I_i(n: int, periodic: bool = False) -> sp.csr_matrix:
    """eq. (23): ``I_i = 1 + (1/8) d_{i-} d_{i+}`` on ``n`` columns (zero outside unless periodic)."""
    main = np.full(n, 1.0 - 2.0 / 8.0)
    off = np.full(n - 1, 1.0 / 8.0)
    M = sp.diags([off, main, off], [-1, 0, 1], format="lil")
    if periodic and n > 2:
        M[0, n - 1] = M[n - 1, 0] = 1.0 / 8.0
    return M.tocsr()


def I_i_inv(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """eq. (23)'s inverse applied along ``axis`` (columns i), zero outside: a tridiagonal solve.
    The symbol of I_i is ``1 - sin^2(k/2)/2 >= 1/2``, so it is always invertible."""
    x = np.moveaxis(np.asarray(x, float), axis, 0)
    n = x.shape[0]
    ab = np.zeros((3, n))
    ab[0, 1:] = ab[2, :-1] = 1.0 / 8.0
    ab[1] = 1.0 - 2.0 / 8.0
    y = sla.solve_banded((1, 1), ab, x.reshape(n, -1)).reshape(x.shape)
    return np.moveaxis(y, 0, axis)


def d_i(n: int, periodic: bool = False) -> sp.csr_matrix:
    """eq. (23): ``d_i v_i = (v_{i+1} - v_{i-1}) / 2``."""
    M = sp.diags([np.full(n - 1, -0.5), np.full(n - 1, 0.5)], [-1, 1], format="lil")
    if periodic and n > 2:
        M[0, n - 1], M[n - 1, 0] = -0.5, 0.5
    return M.tocsr()


def d_im_d_ip(n: int, periodic: bool = False) -> sp.csr_matrix:
    """``d_{i-} d_{i+} v_i = v_{i+1} - 2 v_i + v_{i-1}`` (2a = 1)."""
    M = sp.diags([np.ones(n - 1), np.full(n, -2.0), np.ones(n - 1)], [-1, 0, 1], format="lil")
    if periodic and n > 2:
        M[0, n - 1] = M[n - 1, 0] = 1.0
    return M.tocsr()


# ---------------------------------------------------------------------------- the grid
@dataclass(frozen=True)
class ReducedGrid:
    """Nodes and contacts of the discretized reduced problem on a scene's triangle."""

    scene: Scene
    refine: int
    h: float  # h' = sqrt(k_t/2)/sin a0: one lattice step in eta'
    d: float  # node spacing h'/refine
    node_i: np.ndarray
    node_m: np.ndarray
    top: np.ndarray  # M_i per column
    index: np.ndarray  # (L, max M + 1) -> node, -1 outside
    ec_lo: np.ndarray  # eta contacts: lower and upper node
    ec_hi: np.ndarray
    ec_j: np.ndarray  # lattice eta contact (i, j) it belongs to, -1 in the top half-cell
    ec_depth: np.ndarray  # particles above the contact (N^0 = -g_eta depth in the paper's form)
    xc_a: np.ndarray  # xi contacts (i, m)-(i+1, m)
    xc_b: np.ndarray
    N0_eta: np.ndarray  # N^0_eta per eta contact (full units)
    N0p: np.ndarray  # N'^0 = (2 mu / k_t) N^0_eta per eta contact (eq. (26))
    mu_p: float

    @property
    def n_nodes(self) -> int:
        return self.node_i.size

    @property
    def ec_i(self) -> np.ndarray:
        return self.node_i[self.ec_lo]

    @property
    def eta_prime_nodes(self) -> np.ndarray:
        return self.node_m * self.d


def _full_N0_eta(scene: Scene) -> np.ndarray:
    """The full model's initial N^0 on eta contacts as an (L, L) array over lower sites (i, j)."""
    ops = build_operators(scene)
    N0 = initial_state(ops).N0
    lat = ops.lat
    ci, cj = lat.contact_ij()
    A = np.full((scene.L, scene.L), np.nan)
    e = lat.is_eta
    A[ci[e], cj[e]] = N0[e]
    return A


def reduced_grid(scene: Scene, refine: int = 1, N0: str = "full") -> ReducedGrid:
    """The triangle of ``scene`` in (i, eta') with ``refine`` eta'-steps per lattice step (odd).

    ``N0='full'``: ``N'^0`` from the full model's frictionless initial state (eq. (26)), which
    carries the walls' extra load (column 0 and row 0 are far more compressed than the bulk);
    ``'paper'``: ``N^0_eta = -g_eta (L - 1 - i - j)`` everywhere (Sec. 4). Between lattice
    contacts N^0 is interpolated in proportion to the depth.
    """
    if not isinstance(scene, Scene):
        raise SceneError(f"scene must be a linmodel.Scene, got {type(scene).__name__}")
    if isinstance(refine, bool) or int(refine) != refine or refine < 1 or refine % 2 == 0:
        raise SceneError(f"refine must be an odd integer >= 1, got {refine!r}")
    if N0 not in N0_SOURCES:
        raise SceneError(f"N0 must be one of {N0_SOURCES}, got {N0!r}")
    # v' and phi on about refine nodes per site, and the full model's initial state for N'^0: both
    # are checked before anything is allocated
    nodes = float(scene.n_sites) * refine
    check_memory(scene, need=max(estimate_bytes(scene), factorization_bytes(2 * nodes, nodes)),
                 what=f"the reduced model at L = {scene.L} with refine = {refine}")
    if scene.kw is not None or scene.rotating != "xi":
        raise SceneError("the reduced model is set up for rigid walls with the xi-wall rotating "
                         "(kw=None, rotating='xi')")
    r = int(refine)
    L = scene.L
    s = math.sin(scene.a0)
    h = math.sqrt(scene.kt / 2.0) / s
    d = h / r
    top = r * (L - 1 - np.arange(L)) + (r - 1) // 2
    index = -np.ones((L, int(top.max()) + 1), dtype=np.int64)
    ni, nm = [], []
    for i in range(L):
        ni.append(np.full(top[i] + 1, i))
        nm.append(np.arange(top[i] + 1))
    node_i, node_m = np.concatenate(ni), np.concatenate(nm)
    index[node_i, node_m] = np.arange(node_i.size)
    has_up = node_m < top[node_i]
    ec_lo = np.nonzero(has_up)[0]
    ec_hi = index[node_i[ec_lo], node_m[ec_lo] + 1]
    ec_m = node_m[ec_lo]
    ec_i = node_i[ec_lo]
    jtop = L - 1 - ec_i
    ec_j = np.where(ec_m < r * jtop, ec_m // r, -1)
    # depth in particles of the contact's midpoint below the surface at j_top + 1/2
    ec_depth = jtop + 0.5 - (ec_m + 0.5) / r
    paper = -scene.g_eta * ec_depth
    if N0 == "full":
        A = _full_N0_eta(scene)
        jl = np.where(ec_j >= 0, ec_j, jtop - 1)  # the top half-cell takes the top contact's ratio
        jl = np.maximum(jl, 0)
        ratio = A[ec_i, jl] / (-scene.g_eta * (jtop - jl))
        ratio = np.where(np.isfinite(ratio), ratio, 1.0)
        N0_eta = ratio * paper
    else:
        N0_eta = paper
    has_right = np.zeros(node_i.size, bool)
    ok = node_i < L - 1
    has_right[ok] = node_m[ok] <= top[np.minimum(node_i[ok] + 1, L - 1)]
    xc_a = np.nonzero(has_right)[0]
    xc_b = index[node_i[xc_a] + 1, node_m[xc_a]]
    mu_p = math.sqrt(2.0 / scene.kt) * scene.mu
    return ReducedGrid(scene=scene, refine=r, h=h, d=d, node_i=node_i, node_m=node_m, top=top,
                       index=index, ec_lo=ec_lo, ec_hi=ec_hi, ec_j=ec_j, ec_depth=ec_depth, xc_a=xc_a, xc_b=xc_b,
                       N0_eta=N0_eta, N0p=2.0 * scene.mu / scene.kt * N0_eta, mu_p=mu_p)


# ---------------------------------------------------------------------------- operators
def _rows(n_rows, n_cols, rows, cols, vals):
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_rows, n_cols))


@dataclass
class ReducedOperators:
    """Sparse maps of one grid and one form, and the factorized equilibrium system.

    Full unknowns ``y = [v' (nodes), phi (nodes)]`` (eq27: ``v'`` only) ``= P x + theta w``.
    ``Dv y = dv'/deta'`` and ``T2 y + c2 psi = 2 T_eta`` on eta contacts (eq27: ``d_xi v' + psi``).
    """

    grid: ReducedGrid
    form: str
    P: sp.csr_matrix
    w: np.ndarray
    K: sp.csc_matrix
    Kfull: sp.csr_matrix
    Bpsi: sp.csr_matrix  # dE/dy per unit psi
    Dv: sp.csr_matrix
    T2: sp.csr_matrix
    c2: float
    lu: object
    n_solves: int = 0

    def solve(self, theta: float, psi: np.ndarray) -> np.ndarray:
        """Equilibrium (eqs. (22), (24) or (27)) at wall angle theta with slips psi: the full y."""
        rhs = -(self.P.T @ (theta * (self.Kfull @ self.w) + self.Bpsi @ psi))
        x = self.lu.solve(rhs)
        self.n_solves += 1
        return self.P @ x + theta * self.w

    def split(self, y: np.ndarray):
        n = self.grid.n_nodes
        return (y[:n], y[n:]) if self.form == "eq24" else (y, None)

    def two_T(self, y: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """``2 T_eta`` on eta contacts (eq. (20)'s right side over k_t/2; eq. (27): ``d_xi v' + psi``)."""
        return self.T2 @ y + self.c2 * psi

    def capacity(self, y: np.ndarray) -> np.ndarray:
        """``C' = -(N'^0 + mu' dv'/deta')``: the Coulomb bound on ``|2 T_eta|`` (eqs. (20), (25), (27))."""
        g = self.grid
        return -(g.N0p + g.mu_p * (self.Dv @ y))


def reduced_operators(grid: ReducedGrid, form: str = "eq24") -> ReducedOperators:
    """Assemble and factorize the reduced equilibrium of ``form`` once: 'eq24' is the stationarity
    of the reduced energy with eqs. (15)-(16), whose bulk equations are eqs. (18)-(19) and so
    eqs. (22) and (24); 'eq27' is the long-wavelength limit, eq. (27)."""
    if form not in FORMS:
        raise SceneError(f"form must be one of {FORMS}, got {form!r}")
    g = grid
    n, ne, nx = g.n_nodes, g.ec_lo.size, g.xc_a.size
    d = g.d
    ny = 2 * n if form == "eq24" else n
    er = np.arange(ne)
    Dv = _rows(ne, ny, [er, er], [g.ec_hi, g.ec_lo], [np.full(ne, 1 / d), np.full(ne, -1 / d)])
    xr = np.arange(nx)
    if form == "eq24":
        P_phi = n  # phi offset in y
        # T_xi = v'_b - v'_a - (phi_a + phi_b)/2 (eq. (15))
        Bx = _rows(nx, ny, [xr] * 4, [g.xc_b, g.xc_a, P_phi + g.xc_a, P_phi + g.xc_b],
                   [np.ones(nx), -np.ones(nx), np.full(nx, -0.5), np.full(nx, -0.5)])
        # T_eta = (phi_lo + phi_hi)/2 (+ psi) (eq. (16))
        rows, cols, vals = [er, er], [P_phi + g.ec_lo, P_phi + g.ec_hi], [np.full(ne, 0.5), np.full(ne, 0.5)]
        Bt = _rows(ne, ny, rows, cols, vals)
        Kfull = (d * (0.5 * (Dv.T @ Dv) + Bt.T @ Bt + Bx.T @ Bx)).tocsr()
        Bpsi = (d * Bt.T).tocsr()
        T2, c2 = 2.0 * Bt, 2.0
    else:
        Gx = _rows(nx, ny, [xr, xr], [g.xc_b, g.xc_a], [np.ones(nx), -np.ones(nx)])
        # psi on xi links: the mean of the (up to four) eta contacts around the link
        lo_a, lo_b = g.index[g.node_i[g.xc_a], g.node_m[g.xc_a]], g.index[g.node_i[g.xc_b], g.node_m[g.xc_b]]
        ec_of = -np.ones((n, 2), dtype=np.int64)  # node -> eta contact above (0) and below (1)
        ec_of[g.ec_lo, 0] = er
        ec_of[g.ec_hi, 1] = er
        cand = np.stack([ec_of[lo_a, 0], ec_of[lo_a, 1], ec_of[lo_b, 0], ec_of[lo_b, 1]], axis=1)
        have = cand >= 0
        wgt = have / np.maximum(have.sum(1, keepdims=True), 1)
        rr = np.repeat(xr, 4)
        Q = sp.csr_matrix((wgt.ravel()[have.ravel()], (rr[have.ravel()], cand.ravel()[have.ravel()])), shape=(nx, ne))
        Kfull = (d * (Dv.T @ Dv + Gx.T @ Gx)).tocsr()
        Bpsi = (d * (Gx.T @ Q)).tocsr()
        # d_xi v' at an eta contact: the mean forward difference over the links beside its two nodes
        xi_link_of = -np.ones((n, 2), dtype=np.int64)  # node -> link to the right (0) / left (1)
        xi_link_of[g.xc_a, 0] = xr
        xi_link_of[g.xc_b, 1] = xr
        cl = np.stack([xi_link_of[g.ec_lo, 0], xi_link_of[g.ec_lo, 1], xi_link_of[g.ec_hi, 0],
                       xi_link_of[g.ec_hi, 1]], axis=1)
        hv = cl >= 0
        wl = hv / np.maximum(hv.sum(1, keepdims=True), 1)
        R = sp.csr_matrix((wl.ravel()[hv.ravel()], (np.repeat(er, 4)[hv.ravel()], cl.ravel()[hv.ravel()])),
                          shape=(ne, nx))
        T2, c2 = (R @ Gx).tocsr(), 1.0
    # q = P x + theta w: v' = -theta i on both walls, and one phi pinned against the
    # alternating null rotation (the lattice's, end of Sec. 2)
    fixed_v = (g.node_m == 0) | (g.node_i == 0)
    free = list(np.nonzero(~fixed_v)[0])
    if form == "eq24":
        free += list(n + np.arange(1, n))
    free = np.array(free)
    P = sp.csr_matrix((np.ones(free.size), (free, np.arange(free.size))), shape=(ny, free.size))
    w = np.zeros(ny)
    w[:n][g.node_m == 0] = -g.node_i[g.node_m == 0]
    K = (P.T @ Kfull @ P).tocsc()
    lu = spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    return ReducedOperators(grid=g, form=form, P=P, w=w, K=K, Kfull=Kfull, Bpsi=Bpsi, Dv=Dv.tocsr(), T2=T2.tocsr(),
                            c2=c2, lu=lu)


def project_null_phi(grid: ReducedGrid, phi: np.ndarray) -> np.ndarray:
    """phi without the zero-energy alternating rotation ``(-1)^(i+m)`` (the solver pins one phi;
    like the full model's output, the orthogonal member of the family is shown). No T changes."""
    a = (-1.0) ** (grid.node_i + grid.node_m)
    return phi - (phi @ a) / (a @ a) * a


def reduced_slip_update(ro: ReducedOperators, y: np.ndarray, psi: np.ndarray):
    """The Coulomb check and slip update (eq. (25) / 27 with eq. (14)'s rule): where ``|2T| > max(C', 0)``,
    change psi with v' and phi held so that ``2T = sign(T) max(C', 0)``. Returns (broken, new psi)."""
    t2 = ro.two_T(y, psi)
    lim = np.maximum(ro.capacity(y), 0.0)
    broken = np.abs(t2) > lim
    dpsi = np.where(broken, (np.sign(t2) * lim - t2) / ro.c2, 0.0)
    return broken, psi + dpsi
