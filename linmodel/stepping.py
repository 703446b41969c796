"""The paper's quasi-static loop (Sec. 3): (1) equilibrium for the current wall and slips,
(2) Coulomb check and slip update by eq. 14, (3) ``theta += dtheta``.

Two implementations of the *same* loop:

``step_direct``   one equilibrium solve per step (a factorized direct solver, or the paper's
                  CG). The reference.
``FastStepper``   the same sequence of states without a solve per step. The equilibrium is
                  linear in (theta, Psi), so the contact forces after a slip update are
                  ``F += M[:, broken] dPsi`` with ``M[:, c]`` the (cached) response of every
                  contact force to a unit slip at contact c, and ``F += dtheta F1`` per step.
                  Between exact re-solves (syncs) only *candidate* contacts, those near the
                  Coulomb limit, are updated and checked; at each sync a bound on how far any
                  other contact could have moved certifies that none of them could have broken
                  (else the interval is redone with them as candidates). So the slip sequence is
                  the paper loop's, up to round-off.
"""
from __future__ import annotations

import numpy as np

from .coulomb import coulomb_limit, slip_update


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


def step_direct(ctx: StepContext, k: int, Psi: np.ndarray):
    """One paper step at ``theta_k``; returns q, N, T (after the update), broken mask and new Psi."""
    q, N, T = ctx.solve_state(ctx.theta(k), Psi)
    broken, dPsi, T_new = slip_update(N, T, ctx.ops.sgn, ctx.mu, ctx.kt)
    return q, N, T_new, broken, Psi + dPsi


class ResponseCache:
    """Columns ``M[:, c] = d[N; T]/dPsi_c`` (length 2 nc), solved once per contact that slips."""

    def __init__(self, ctx: StepContext):
        self.ctx = ctx
        nc = ctx.nc
        self.pos = -np.ones(nc, dtype=np.int64)
        self.cols = np.zeros((2 * nc, 64), order="F")
        self.n = 0
        self.n_solves = 0

    def ensure(self, idx: np.ndarray) -> np.ndarray:
        """Column positions of contacts ``idx``, solving for those not cached yet."""
        new = idx[self.pos[idx] < 0]
        if new.size:
            ops, nc = self.ctx.ops, self.ctx.nc
            while self.n + new.size > self.cols.shape[1]:
                grown = np.zeros((2 * nc, 2 * self.cols.shape[1]), order="F")
                grown[:, : self.n] = self.cols[:, : self.n]
                self.cols = grown
            X = self.ctx.solver.solve_many(ops.Bpsi[:, new].toarray())
            self.n_solves += new.size
            Q = ops.P @ X  # no theta part: a slip moves no wall
            block = np.vstack([ops.BN @ Q, ops.BT @ Q])
            block[nc + new, np.arange(new.size)] += ops.sgn[new]  # the direct sgn Psi term of T
            self.cols[:, self.n : self.n + new.size] = block
            self.pos[new] = np.arange(self.n, self.n + new.size)
            self.n += new.size
        return self.pos[idx]


class FastStepper:
    """The paper loop with incremental contact forces and certified candidate sets."""

    def __init__(self, ctx: StepContext, F1: np.ndarray, sync_every: int = 200, safety: float = 3.0):
        self.ctx = ctx
        self.F1 = F1  # d[N; T]/dtheta with slips fixed
        self.cache = ResponseCache(ctx)
        self.sync_every = max(1, int(sync_every))
        self.safety = safety
        self.sticky = np.zeros(ctx.nc, bool)  # contacts once found to need watching
        self.n_rollbacks = 0
        self.n_syncs = 0
        self.max_drift = 0.0  # incremental against exact forces at syncs (relative)
        self.candidates_max = 0

    def _margin(self, N, T):
        """``max(-mu N, 0) - k_t |T|``: eq. 14 fails where this is negative."""
        return self.ctx.kt * coulomb_limit(N, self.ctx.mu, self.ctx.kt) - self.ctx.kt * np.abs(T)

    def run(self, k0: int, k1: int, Psi: np.ndarray, on_step, must_sync=()):
        """Advance steps k0..k1 (inclusive), calling ``on_step(k, info)`` after each update.

        ``info``: ``exact`` (a sync step: ``q``, ``N``, ``T`` complete), else ``N``, ``T``
        only on the candidate contacts ``cand``; ``broken`` (global indices) and ``Psi``.
        Steps in ``must_sync`` (snapshots) are always syncs.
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
            while True:
                events = []
                ok, Psi_new, pend = self._interval(k, kend, Psi, F, q, events)
                if ok:
                    break
                self.n_rollbacks += 1
            for kk, info in events:
                on_step(kk, info)
            Psi, pending = Psi_new, (kend, pend[0], pend[1]) if pend is not None else None
            k = kend
        return Psi

    def _interval(self, k, kend, Psi, F, q, events):
        """Steps k..kend-1 from the exact forces F at step k; returns (certified, Psi, pending)."""
        ctx, nc, cache = self.ctx, self.ctx.nc, self.cache
        N, T = F[:nc], F[nc:]
        Psi_eq = Psi
        broken, dPsi, T_new = slip_update(N, T, ctx.ops.sgn, ctx.mu, ctx.kt)
        idx = np.nonzero(broken)[0]
        if idx.size:
            p = cache.ensure(idx)
            F = F + cache.cols[:, p] @ dPsi[idx]
            Psi = Psi + dPsi
        events.append((k, dict(exact=True, q=q, N=N, T=T_new, broken=idx, Psi=Psi, Psi_eq=Psi_eq, cand=None)))
        if kend == k + 1:
            return True, Psi, None
        F = F + ctx.dtheta * self.F1  # forces at step k+1, before its update
        nsteps = kend - k - 1
        m_start = self._margin(F[:nc], F[nc:])
        drift = nsteps * ctx.dtheta * (ctx.mu * np.abs(self.F1[:nc]) + ctx.kt * np.abs(self.F1[nc:]))
        cand = (m_start < self.safety * drift + 1e-14) | self.sticky
        C = np.nonzero(cand)[0]
        self.candidates_max = max(self.candidates_max, C.size)
        rows = np.r_[C, C + nc]
        nC = C.size
        FC = F[rows]
        MC = cache.cols[rows, : cache.n] if cache.n else np.zeros((rows.size, 0))
        F1C = self.F1[rows]
        sgnC = ctx.ops.sgn[C]
        absslip = np.zeros(nc)  # sum of |dPsi| per contact over the interval, for the bound
        for kk in range(k + 1, kend):
            NC, TC = FC[:nC], FC[nC:]
            lim = coulomb_limit(NC, ctx.mu, ctx.kt)
            br = np.abs(TC) > lim
            if br.any():
                loc = np.nonzero(br)[0]
                gidx = C[loc]
                Tn = np.sign(TC[loc]) * lim[loc]
                d = sgnC[loc] * (Tn - TC[loc])
                had = cache.n
                p = cache.ensure(gidx)
                if cache.n != had:
                    MC = cache.cols[rows, : cache.n]
                Psi = Psi.copy()
                Psi[gidx] += d
                absslip[gidx] += np.abs(d)
                FC = FC + MC[:, p] @ d
                Tout = TC.copy()
                Tout[loc] = Tn
                events.append((kk, dict(exact=False, N=NC, T=Tout, broken=gidx, Psi=Psi, cand=C)))
            else:
                events.append((kk, dict(exact=False, N=NC, T=TC, broken=C[:0], Psi=Psi, cand=C)))
            FC = FC + ctx.dtheta * F1C
        # certificate: bound how far every non-candidate's margin can have moved
        s = np.nonzero(absslip)[0]
        use = drift.copy()
        if s.size:
            bound = np.abs(cache.cols[:, cache.pos[s]]) @ absslip[s]
            use += ctx.mu * bound[:nc] + ctx.kt * bound[nc:]
        bad = ~cand & (m_start - use < 0)
        if bad.any():
            self.sticky |= bad
            return False, Psi, None
        return True, Psi, (rows, FC)
