"""The fast stepper's per-step candidate loop, compiled: one job, the loop between two syncs.

Why numba: the loop runs about 10^5 steps per run, each over a few hundred to a few thousand
candidate contacts. In NumPy every step pays the interpreter's per-call overhead a dozen times
and allocates temporaries for eq. 14's check and the slip update; compiled, a step is one pass
over the candidates and one pass over the broken contacts' response columns. Numba compiles
plain loops over NumPy arrays with no build step (``cache=True`` keeps the machine code between
runs), and with ``fastmath`` off it keeps IEEE arithmetic operation by operation (no reordered
sums, no fused multiply-adds), so the kernel reproduces the NumPy path (``linmodel.steploop``)
bit for bit. That matters: late in a run the paper loop amplifies any change of rounding.

The arithmetic both paths share, per step and candidate row r (``linmodel.steploop``):
``F_r <- (...((F_r + M[r, j1] dPsi_j1) + M[r, j2] dPsi_j2) ...) + dtheta F1_r`` over the broken
contacts j1 < j2 < ... in that order, each product rounded on its own.
"""
from __future__ import annotations

import math

from numba import njit

# statuses of candidate_steps
DONE, NEED_COLUMNS, LOG_FULL = 0, 1, 2


@njit(cache=True)
def broken_contacts_nb(N, T, sgn, mu, kt, loc, T_new, dPsi):
    """Eq. (14) on the contacts where it fails, the compiled twin of
    ``linmodel.coulomb.broken_contacts`` (held to it bit for bit by tests/test_kernel.py):
    writes ``loc`` (contacts with ``k_t |T| > -mu N``, ascending), ``T_new = sign(T) max(-mu N, 0)
    / k_t`` and ``dPsi = sgn (T_new - T)`` there into the first entries of the output arrays and
    returns how many."""
    n = 0
    for i in range(N.size):
        m = -mu * N[i]
        if not (m > 0.0 or m != m):  # np.maximum(m, 0.0), NaN kept
            m = 0.0
        lim = m / kt
        t = T[i]
        if abs(t) > lim:
            tn = math.copysign(lim, t)
            loc[n] = i
            T_new[n] = tn
            dPsi[n] = sgn[i] * (tn - t)
            n += 1
    return n


@njit(cache=True)
def candidate_steps(FC, F1C, sgnC, mu, kt, MHt, locH, C, Psi, absslip, kk, kend, k_first,
                    ptr, idx, loc, T_new, dPsi):
    """Steps ``kk .. kend - 1`` of an interval on the candidate contacts ``C``.

    ``FC = [N_C; T_C]`` holds the forces at step ``kk`` before its update, ``F1C = dtheta F1``
    on the same rows, ``MHt[locH[i]]`` the response column of candidate i on those rows (row
    of a C-ordered block; ``locH[i] < 0``: not cached). Per step: eq. 14, ``Psi[C[loc]] += dPsi``,
    ``absslip[loc] += |dPsi|``, the broken global contacts appended to the CSR log
    (``ptr[k - k_first] .. ptr[k + 1 - k_first]`` into ``idx``), then the force update.

    Returns ``(k, status, n)``: ``status`` DONE (k = kend), NEED_COLUMNS (at step k the n broken
    candidates ``loc[:n]`` include some without a column; nothing of step k was applied, so
    the caller adds the columns and calls again from k) or LOG_FULL (``idx`` cannot take step
    k's n entries; grow it and call again from k).
    """
    n2 = FC.size
    while kk < kend:
        n = broken_contacts_nb(FC[: sgnC.size], FC[sgnC.size :], sgnC, mu, kt, loc, T_new, dPsi)
        for a in range(n):
            if locH[loc[a]] < 0:
                return kk, NEED_COLUMNS, n
        s = kk - k_first
        if ptr[s] + n > idx.size:
            return kk, LOG_FULL, n
        for a in range(n):
            i = loc[a]
            d = dPsi[a]
            Psi[C[i]] += d
            absslip[i] += abs(d)
            idx[ptr[s] + a] = C[i]
            loc[a] = locH[i]  # from here on: the broken contacts' rows of MHt
        ptr[s + 1] = ptr[s] + n
        add_columns(FC, MHt, loc, dPsi, n)
        for r in range(n2):
            FC[r] += F1C[r]
        kk += 1
    return kk, DONE, 0


@njit(cache=True)
def add_columns(FC, MHt, cols, d, n):
    """``FC += sum_a MHt[cols[a]] d[a]`` over ``a < n``, the products added one after the other
    in the order of ``a`` (linmodel.steploop.add_columns, the same sums); four columns per pass
    over ``FC``, a quarter of its loads and stores."""
    n2 = FC.size
    a = 0
    while a + 4 <= n:
        c0, c1, c2, c3 = MHt[cols[a]], MHt[cols[a + 1]], MHt[cols[a + 2]], MHt[cols[a + 3]]
        d0, d1, d2, d3 = d[a], d[a + 1], d[a + 2], d[a + 3]
        for r in range(n2):
            FC[r] = (((FC[r] + c0[r] * d0) + c1[r] * d1) + c2[r] * d2) + c3[r] * d3
        a += 4
    while a < n:
        c0, d0 = MHt[cols[a]], d[a]
        for r in range(n2):
            FC[r] += c0[r] * d0
        a += 1


def add_columns_to(FC, MHt, cols, d):
    """``add_columns`` with the NumPy path's signature (``linmodel.steploop.add_columns``)."""
    add_columns(FC, MHt, cols, d, cols.size)


@njit(cache=True)
def gather_rows(blkT, l, rows, out, sel):
    """``out[sel[a]] = blkT[l[a]][rows]``: cached columns (rows of a block's transpose) restricted
    to the candidate rows; a copy, so the NumPy path's fancy indexing gives the same bits."""
    for a in range(l.size):
        src = blkT[l[a]]
        dst = out[sel[a]]
        for i in range(rows.size):
            dst[i] = src[rows[i]]
