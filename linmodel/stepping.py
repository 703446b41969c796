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
            if self.n + new.size > self.cols.shape[1]:
                # grow by half, not double: at L = 300 a column is 1.4 MB and thousands slip
                cap = max(self.n + new.size, int(1.5 * self.cols.shape[1]))
                grown = np.zeros((2 * nc, cap), order="F")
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
        self.use_prev = None  # slip part of the last certificate bound: predicts the next one
        self.nsteps_prev = 1
        self.n_rollbacks = 0
        self.n_syncs = 0
        self.max_drift = 0.0  # incremental against exact forces at syncs (relative)
        self.candidates_max = 0

    def _margin(self, N, T):
        """``max(-mu N, 0) - k_t |T|``: eq. 14 fails where this is negative."""
        return self.ctx.kt * coulomb_limit(N, self.ctx.mu, self.ctx.kt) - self.ctx.kt * np.abs(T)

    def run(self, k0: int, k1: int, Psi: np.ndarray, on_step, must_sync=()):
        """Advance steps k0..k1 (inclusive), calling ``on_step(k, info)`` after each update.

        ``info``: at a sync step ``exact`` is True and ``q, N, T, Psi, Psi_eq`` are complete;
        between syncs ``N, T`` hold the candidate contacts only. ``broken`` (global contact
        indices) is always there. Steps in ``must_sync`` (snapshots) are always syncs.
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
                events = []
                ok, Psi_new, pend = self._interval(k, kend, Psi, F, q, events, extra)
                if ok:
                    break
                self.n_rollbacks += 1
                extra |= pend  # watch the contacts the certificate could not clear, and redo
            for kk, info in events:
                on_step(kk, info)
            Psi, pending = Psi_new, (kend, pend[0], pend[1]) if pend is not None else None
            k = kend
        return Psi

    def _interval(self, k, kend, Psi, F, q, events, extra):
        """Steps k..kend-1 from the exact forces F at step k.

        Returns ``(True, Psi, (rows, FC))`` when certified, else ``(False, None, bad)``."""
        ctx, nc, cache = self.ctx, self.ctx.nc, self.cache
        mu, kt = ctx.mu, ctx.kt
        N, T = F[:nc], F[nc:]
        Psi_eq = Psi
        broken, dPsi, T_new = slip_update(N, T, ctx.ops.sgn, mu, kt)
        idx = np.nonzero(broken)[0]
        Psi = Psi + dPsi
        if idx.size:
            p = cache.ensure(idx)
            F = F + cache.cols[:, p] @ dPsi[idx]
        events.append((k, dict(exact=True, q=q, N=N, T=T_new, broken=idx, Psi=Psi.copy(), Psi_eq=Psi_eq)))
        if kend == k + 1:
            return True, Psi, None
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
        nC = C.size
        FC = F[rows]
        F1C = self.F1[rows] * ctx.dtheta
        sgnC = ctx.ops.sgn[C]
        # response columns of the cached candidates, restricted to candidate rows, contiguous:
        # a dense product beats gathering columns once many of them slip in a step
        posC = cache.pos[C]
        H = np.nonzero(posC >= 0)[0]
        MH = np.asfortranarray(cache.cols[np.ix_(rows, posC[H])])
        locH = -np.ones(nC, dtype=np.int64)
        locH[H] = np.arange(H.size)
        absslip = np.zeros(nC)  # sum of |dPsi| per candidate over the interval, for the bound
        for kk in range(k + 1, kend):
            NC, TC = FC[:nC], FC[nC:]
            lim = np.maximum(-mu * NC, 0.0) / kt
            br = np.abs(TC) > lim
            loc = np.flatnonzero(br)
            if loc.size:
                Tn = np.copysign(lim[loc], TC[loc])
                d = sgnC[loc] * (Tn - TC[loc])
                if (locH[loc] < 0).any():
                    new = loc[locH[loc] < 0]
                    p = cache.ensure(C[new])
                    MH = np.asfortranarray(np.column_stack([MH, cache.cols[np.ix_(rows, p)]]))
                    locH[new] = np.arange(MH.shape[1] - new.size, MH.shape[1])
                gidx = C[loc]
                Psi[gidx] += d
                absslip[loc] += np.abs(d)
                if 4 * loc.size > MH.shape[1]:
                    dv = np.zeros(MH.shape[1])
                    dv[locH[loc]] = d
                    FC += MH @ dv
                else:
                    FC += MH[:, locH[loc]] @ d
                Tout = TC.copy()
                Tout[loc] = Tn
                events.append((kk, dict(exact=False, N=NC, T=Tout, broken=gidx)))
            else:
                events.append((kk, dict(exact=False, N=NC, T=TC, broken=C[:0])))
            FC += F1C
        # certificate: bound how far every non-candidate's margin can have moved
        s = np.flatnonzero(absslip)
        bound = np.zeros(2 * nc)
        for b in range(0, s.size, 128):  # in blocks: at L = 300 one column is 1.4 MB
            sb = s[b : b + 128]
            bound += np.abs(cache.cols[:, cache.pos[C[sb]]]) @ absslip[sb]
        use_slip = mu * bound[:nc] + kt * bound[nc:]
        self.use_prev, self.nsteps_prev = use_slip, nsteps
        bad = ~cand & (m_start - drift - use_slip < 0)
        if bad.any():
            return False, None, bad
        return True, Psi, (rows, FC)
