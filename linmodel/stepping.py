"""The paper's quasi-static loop (Sec. 3): (1) equilibrium for the current wall and slips,
(2) Coulomb check and slip update by eq. (14), (3) ``theta += dtheta``.

Two implementations of the *same* loop:

``step_at``       one equilibrium solve per step (a factorized direct solver, or the paper's
                  CG). The reference.
``FastStepper``   the same sequence of states without a solve per step. The equilibrium is
                  linear in (theta, Psi), so the contact forces after a slip update are
                  ``F += M[:, broken] dPsi`` with ``M[:, c]`` the (cached) response of every
                  contact force to a unit slip at contact c, and ``F += dtheta F1`` per step.
                  Between exact re-solves (syncs) only *candidate* contacts, those near the
                  Coulomb limit, are updated and checked; at each sync a bound on how far any
                  other contact could have moved certifies that none of them could have broken
                  (else the interval is redone with them as candidates). So the slip sequence is
                  the paper loop's, up to round-off. The steps between syncs run in
                  linmodel.steploop: compiled (linmodel.kernel) or in NumPy, with the same bits;
                  this module drives them (syncs, response columns, certificate, rollbacks).
"""
from __future__ import annotations

import numpy as np

from .coulomb import coulomb_limit, slip_update
from .memory import available_bytes
from .solver import SolverError
from .steploop import (
    DONE,
    NEED_COLUMNS,
    CandidateBlock,
    SlipLog,
    choose_kernel,
    functions,
)


class StepContext:
    """What every step needs: operators, solver, linear response, and the step grid."""

    def __init__(self, ops, solver, dtheta):
        self.ops = ops
        self.solver = solver
        self.dtheta = float(dtheta)
        self.nc = ops.lat.n_contacts
        self.mu, self.kt = ops.scene.mu, ops.scene.kt

    def theta(self, k: int) -> float:
        # k * dtheta, never accumulated, so the grid does not drift over 10^5 steps
        return k * self.dtheta

    def solve_state(self, theta: float, Psi: np.ndarray):
        """Equilibrium (step 1): reduced solution, full q, N and T."""
        x = self.solver.solve(self.ops.rhs(theta, Psi))
        q = self.ops.expand(x, theta)
        N, T = self.ops.forces(q, Psi)
        return q, N, T


def step_at(ctx: StepContext, theta: float, Psi: np.ndarray):
    """One paper step at wall angle ``theta``: equilibrium, then eq. (14)'s slip update.

    Returns q, N, T (after the update), the broken mask and the new Psi."""
    q, N, T = ctx.solve_state(theta, Psi)
    broken, dPsi, T_new = slip_update(N, T, ctx.ops.sgn, ctx.mu, ctx.kt)
    return q, N, T_new, broken, Psi + dPsi



class ResponseCache:
    """Columns ``M[:, c] = d[N; T]/dPsi_c`` (length 2 nc), solved once per contact that slips.

    Columns live in fixed-size blocks that are never copied or regrown: at L = 300 one column is
    1.4 MB and ~1,700 of them slip, so a regrowing array would hold two copies at its peak.
    Beside each column the cache keeps its *tile maxima* ``W[c, t] = max over contacts r in
    lattice tile t of (mu |M_N[r, c]| + k_t |M_T[r, c]|)``: a bound on how far a slip at c can move
    any margin in tile t, which lets the certificate skip reading whole columns.
    """

    BLOCK = 64
    TILE = 8  # lattice sites per tile side

    def __init__(self, ctx: StepContext):
        self.ctx = ctx
        nc = ctx.nc
        self.pos = -np.ones(nc, dtype=np.int64)
        self.blocks: list[np.ndarray] = []
        self.n = 0
        self.n_solves = 0
        ci, cj = ctx.ops.lat.contact_ij()
        ti, tj = ci // self.TILE, cj // self.TILE
        tile = ti * (int(tj.max()) + 1) + tj
        _, self.tile_of = np.unique(tile, return_inverse=True)
        self.n_tiles = int(self.tile_of.max()) + 1
        self._tile_order = np.argsort(self.tile_of, kind="stable")
        self._tile_starts = np.searchsorted(self.tile_of[self._tile_order], np.arange(self.n_tiles))
        self.W = np.zeros((0, self.n_tiles))

    def ensure(self, idx: np.ndarray) -> np.ndarray:
        """Column positions of contacts ``idx``, solving for those not cached yet."""
        new = np.unique(idx[self.pos[idx] < 0])
        for b in range(0, new.size, self.BLOCK):
            self._add(new[b : b + self.BLOCK])
        return self.pos[idx]

    def _add(self, new: np.ndarray):
        ops, nc = self.ctx.ops, self.ctx.nc
        X = self.ctx.solver.solve_many(ops.Bpsi[:, new].toarray())
        self.n_solves += new.size
        Q = ops.P @ X  # no theta part: a slip moves no wall
        block = np.vstack([ops.BN @ Q, ops.BT @ Q])
        block[nc + new, np.arange(new.size)] += ops.sgn[new]  # the direct sgn Psi term of T
        v = self.ctx.mu * np.abs(block[:nc]) + self.ctx.kt * np.abs(block[nc:])
        W = np.maximum.reduceat(v[self._tile_order], self._tile_starts, axis=0).T
        self.W = np.vstack([self.W, W])
        done = 0
        while done < new.size:
            if self.n % self.BLOCK == 0:
                need = 2 * nc * self.BLOCK * 8
                if need > available_bytes():
                    raise SolverError(f"out of memory: {self.n} response columns of {2 * nc * 8 / 1e6:.3g} MB are "
                                      f"cached and the next block of {self.BLOCK} needs {need / 1e9:.3g} GB more "
                                      "than is available; method='direct' needs no cache")
                self.blocks.append(np.zeros((2 * nc, self.BLOCK), order="F"))
            off = self.n % self.BLOCK
            take = min(self.BLOCK - off, new.size - done)
            self.blocks[-1][:, off : off + take] = block[:, done : done + take]
            self.pos[new[done : done + take]] = np.arange(self.n, self.n + take)
            self.n += take
            done += take

    def _by_block(self, p: np.ndarray):
        b, l = np.divmod(p, self.BLOCK)
        for bb in np.unique(b):
            sel = np.flatnonzero(b == bb)
            yield self.blocks[bb], l[sel], sel

    def matvec(self, p: np.ndarray, w: np.ndarray, add) -> np.ndarray:
        """``sum_k M[:, p_k] w_k`` over all 2 nc rows, block by block with ``add``
        (linmodel.steploop.add_columns or its compiled twin: the same running sum)."""
        out = np.zeros(2 * self.ctx.nc)
        for blk, l, sel in self._by_block(p):
            add(out, blk.T, l, w[sel])
        return out

    def gather(self, rows: np.ndarray, p: np.ndarray, copy=None) -> np.ndarray:
        """The dense block ``M[rows][:, p]`` (Fortran order; ``copy`` as in ``gather_t``)."""
        out = np.empty((rows.size, p.size), order="F")
        if copy is not None:
            self.gather_t(rows, p, out.T, copy)
            return out
        for blk, l, sel in self._by_block(p):
            out[:, sel] = blk[np.ix_(rows, l)]
        return out

    def gather_t(self, rows: np.ndarray, p: np.ndarray, out: np.ndarray, copy=None):
        """``out[k] = M[rows, p_k]``: the columns ``p`` on ``rows``, as the rows of a C-ordered
        ``out`` (a block's columns are contiguous, so ``blk.T`` reads them as rows). ``copy``:
        a compiled ``(blkT, l, rows, out, sel)`` doing the same (linmodel.kernel.gather_rows)."""
        for blk, l, sel in self._by_block(p):
            if copy is None:
                out[sel] = blk.T[l][:, rows]
            else:
                copy(blk.T, l, rows, out, sel)


class FastStepper:
    """The paper loop with incremental contact forces and certified candidate sets.

    ``kernel``: which implementation of the per-step candidate loop runs (linmodel.steploop:
    'numba' or 'numpy', same results; None: ``$LINMODEL_KERNEL``, else numba if importable)."""

    # slips at a sync above which one solve beats adding their columns; None: from the costs,
    # RESOLVE_COST (a solve's time per factor non-zero over a column add's time per entry)
    # times the factor's non-zeros over the column length
    resolve_above = None
    RESOLVE_COST = 10.0  # benchmarks/results/bench_kernel_micro.csv, part resolve

    def __init__(self, ctx: StepContext, F1: np.ndarray, sync_every: int = 200, safety: float = 3.0,
                 kernel: str | None = None):
        self.ctx = ctx
        self.F1 = F1  # d[N; T]/dtheta with slips fixed
        self.cache = ResponseCache(ctx)
        self.sync_every = max(1, int(sync_every))
        self.safety = safety
        self.kernel = choose_kernel(kernel)
        self._steps, self._add, self._copy = functions(self.kernel)
        self.resolve_at = self.resolve_above
        if self.resolve_at is None:
            nnz = getattr(ctx.solver, "factor_nnz", None)
            self.resolve_at = np.inf if nnz is None else self.RESOLVE_COST * nnz / (2 * ctx.nc)
        self.use_prev = None  # slip part of the last certificate bound: predicts the next one
        self.nsteps_prev = 1
        self.log_guess = 64  # entries of the last interval's slip log: the next one's first size
        self.n_rollbacks = 0
        self.n_syncs = 0
        self.max_drift = 0.0  # incremental against exact forces at syncs (relative)
        self.candidates_max = 0
        # the candidate loop's work (benchmarks/bench_kernel.py --parts roofline): response-column
        # entries added (broken contacts x candidate rows, per step), and the part of it on the
        # rows of candidates that broke in their interval (what freezing the others could save)
        self.column_entries = 0
        self.column_entries_broken_rows = 0

    def _margin(self, N, T):
        """``max(-mu N, 0) - k_t |T|``: eq. (14) fails where this is negative."""
        return self.ctx.kt * coulomb_limit(N, self.ctx.mu, self.ctx.kt) - self.ctx.kt * np.abs(T)

    def run(self, k0: int, k1: int, Psi: np.ndarray, on_step, must_sync=()):
        """Advance steps k0..k1 (inclusive), calling ``on_step(k, info)`` after each update.

        ``info``: at a sync step ``exact`` is True and ``q, N, T, Psi, Psi_eq`` are complete;
        between syncs ``exact`` is False and only ``broken`` is there. ``broken`` (global contact
        indices, ascending) is always there. Steps in ``must_sync`` (snapshots) are always syncs.
        """
        ctx = self.ctx
        marks = sorted(int(m) for m in must_sync if k0 < m <= k1)
        pending = None
        k = k0
        while k <= k1:
            q, N, T = ctx.solve_state(ctx.theta(k), Psi)
            self.n_syncs += 1
            F = np.concatenate([N, T])
            if pending is not None and pending[0] == k:
                rows, FC = pending[1], pending[2]
                scale = max(np.abs(F).max(), 1e-300)
                self.max_drift = max(self.max_drift, float(np.abs(FC - F[rows]).max(initial=0.0) / scale))
            kend = min(k1 + 1, (k // self.sync_every + 1) * self.sync_every)  # on the history grid
            for m in marks:
                if k < m < kend:
                    kend = m
                    break
            extra = np.zeros(ctx.nc, bool)
            while True:
                ok, Psi_new, pend, first, log = self._interval(k, kend, Psi, F, q, extra)
                if ok:
                    break
                self.n_rollbacks += 1
                extra |= pend  # watch the contacts the certificate could not clear, and redo
            on_step(k, first)
            if log is not None:
                ptr, idx = log.ptr.tolist(), log.idx
                for s in range(kend - k - 1):
                    on_step(k + 1 + s, dict(exact=False, broken=idx[ptr[s] : ptr[s + 1]]))
            Psi, pending = Psi_new, (kend, pend[0], pend[1]) if pend is not None else None
            k = kend
        return Psi

    def _interval(self, k, kend, Psi, F, q, extra):
        """Steps k..kend-1 from the exact forces F at step k.

        Returns ``(True, Psi, (rows, FC), sync step's info, SlipLog)`` when certified, else
        ``(False, None, bad, None, None)``."""
        ctx, nc, cache = self.ctx, self.ctx.nc, self.cache
        mu, kt = ctx.mu, ctx.kt
        N, T = F[:nc], F[nc:]
        Psi_eq = Psi
        broken, dPsi, T_new = slip_update(N, T, ctx.ops.sgn, mu, kt)
        idx = np.nonzero(broken)[0]
        Psi = Psi + dPsi
        if idx.size > self.resolve_at:
            # many slips at once: one solve is cheaper than reading that many 2 nc columns
            _, N2, T2 = ctx.solve_state(ctx.theta(k), Psi)
            F = np.concatenate([N2, T2])
        elif idx.size:
            p = cache.ensure(idx)
            F = F + cache.matvec(p, dPsi[idx], self._add)
        first = dict(exact=True, q=q, N=N, T=T_new, broken=idx, Psi=Psi.copy(), Psi_eq=Psi_eq)
        if kend == k + 1:
            return True, Psi, None, first, None
        F = F + ctx.dtheta * self.F1  # forces at step k+1, before its update
        nsteps = kend - k - 1
        m_start = self._margin(F[:nc], F[nc:])
        drift = nsteps * ctx.dtheta * (mu * np.abs(self.F1[:nc]) + kt * np.abs(self.F1[nc:]))
        # the last interval's slip bound predicts this one's: watch whatever it could reach
        expect = drift if self.use_prev is None else drift + self.use_prev * (nsteps / self.nsteps_prev)
        cand = (m_start < self.safety * expect + 1e-14) | extra | broken
        C = np.nonzero(cand)[0]
        self.candidates_max = max(self.candidates_max, C.size)
        rows = np.r_[C, C + nc]
        FC, absslip, log, block = self._candidate_loop(k + 1, kend, C, rows, F[rows], Psi)
        # certificate: bound how far every non-candidate's margin can have moved. The tile maxima
        # give a bound per tile for the price of (slipped x tiles); only the contacts that bound
        # cannot clear by a wide margin get the exact bound |M[r, s]| |dPsi_s|, from their rows.
        s = np.flatnonzero(absslip)
        ps, a = cache.pos[C[s]], absslip[s]
        use_slip = (a @ cache.W[ps])[cache.tile_of] if s.size else np.zeros(nc)
        # candidates too: their exact bound is the next interval's prediction (use_prev)
        R = np.flatnonzero(cand | (m_start - drift < self.safety * use_slip))
        if R.size and s.size:
            use_slip[R] = self._slip_bound(R, cand, block, s, ps, a)
        self.use_prev, self.nsteps_prev = use_slip, nsteps
        bad = ~cand & (m_start - drift - use_slip < 0)
        if bad.any():
            return False, None, bad, None, None
        return True, Psi, (rows, FC), first, log

    def _candidate_loop(self, k_first, kend, C, rows, FC, Psi):
        """Steps k_first..kend-1 on the candidates ``C`` (linmodel.steploop), from their forces
        ``FC`` at k_first; ``Psi`` is updated in place. Returns the forces after the last step,
        the sum of |dPsi| per candidate and the log of the broken contacts."""
        ctx = self.ctx
        nC = C.size
        block = CandidateBlock(self.cache, rows, C, self._copy)
        log = SlipLog(k_first, kend - k_first, self.log_guess)
        F1C = self.F1[rows] * ctx.dtheta
        sgnC = ctx.ops.sgn[C]
        absslip = np.zeros(nC)  # sum of |dPsi| per candidate over the interval, for the bound
        loc, T_new, dPsi = np.empty(nC, np.int64), np.empty(nC), np.empty(nC)
        kk = k_first
        while True:
            kk, status, n = self._steps(FC, F1C, sgnC, ctx.mu, ctx.kt, block.MHt, block.locH, C, Psi, absslip,
                                        kk, kend, k_first, log.ptr, log.idx, loc, T_new, dPsi)
            if status == DONE:
                break
            if status == NEED_COLUMNS:
                new = loc[:n][block.locH[loc[:n]] < 0]
                block.add(new)  # the cache solves for the columns it lacks; the kernel resumes at kk
            else:
                log.grow(n)
        self.log_guess = log.used() + 64
        self.column_entries += log.used() * rows.size
        self.column_entries_broken_rows += log.used() * 2 * int(np.count_nonzero(absslip))
        return FC, absslip, log, block

    def _slip_bound(self, R, cand, block, s, ps, a):
        """``sum_s (mu |M_N[r, s]| + k_t |M_T[r, s]|) a_s`` for the contacts ``R`` (all candidates
        and some others): the candidates' rows are in the block already, contiguous; the
        others' come from the cache."""
        mu, kt, nc = self.ctx.mu, self.ctx.kt, self.ctx.nc
        out = np.empty(R.size)
        inC = cand[R]  # R holds every candidate, in order: R[inC] is C
        v = a @ np.abs(block.MHt[block.locH[s]])
        nC = block.C.size
        out[inC] = mu * v[:nC] + kt * v[nC:]
        Ro = R[~inC]
        if Ro.size:
            cache = self.cache
            G = np.abs(cache.gather(np.r_[Ro, Ro + nc], ps, self._copy)) @ a
            out[~inC] = mu * G[: Ro.size] + kt * G[Ro.size :]
        return out
