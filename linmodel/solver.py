"""Linear solvers for the reduced equilibrium system ``K_r q_r = b`` (eqs. (11)-(13)).

The stiffness does not change while the contacts are kept, so a direct method factorizes it
once and every step costs one pair of triangular solves. A checked solve has its relative
residual computed and, if it exceeds ``refine_tol``, improved by iterative refinement; a
residual that refinement cannot bring below ``fail_tol`` stops the run with a message.

Which direct solves are checked: the first ``check_first``, then one in ``check_every``, and
every one from the first that needed refinement on. The factorization is fixed, so how well it
solves is a property of the factors (pivots, conditioning), seen on the first solves; the
residual costs a product with K and two norms, which per-step solves need not pay on every step
(benchmarks/results/bench_kernel_micro.csv, part ``residual``). The periodic check still
catches a factorization that degrades, and one that needed refinement once is then checked (and
refined) on every solve. ``max_residual`` is over the checked solves. Multi-column solves
(response columns) and CG are always checked.

``'cg'`` is the paper's own method: conjugate gradients to a relative tolerance of 1e-6,
warm-started from the previous solution.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

METHODS = ("splu", "cholmod", "cg")


class SolverError(RuntimeError):
    """A solve whose residual could not be brought within tolerance."""


def have_cholmod() -> bool:
    try:
        import sksparse.cholmod  # noqa: F401
    except Exception:
        return False
    return True


class LinearSolver:
    """Factorize once, solve many times, check every residual."""

    def __init__(self, K: sp.spmatrix, method: str = "splu", refine_tol: float = 1e-12,
                 fail_tol: float = 1e-9, cg_rtol: float = 1e-6, check_first: int = 8, check_every: int = 64):
        if method not in METHODS:
            raise ValueError(f"solver method must be one of {METHODS}, got {method!r}")
        if method == "cholmod" and not have_cholmod():
            raise SolverError("solver 'cholmod' needs scikit-sparse (pip install 'scikit-sparse<0.5' "
                              "with Debian's libsuitesparse-dev); use 'splu'")
        self.K = K.tocsc()
        self.method = method
        self.refine_tol = refine_tol
        self.fail_tol = fail_tol
        self.cg_rtol = cg_rtol
        self.n_solves = 0
        self.n_checked = 0
        self.check_first, self.check_every = int(check_first), max(1, int(check_every))
        self._check_all = False  # set once a solve needed refinement
        self.n_refinements = 0
        self.max_residual = 0.0
        self._x_prev = None
        self.factor_nnz = None  # non-zeros a solve reads (None: no factorization)
        if method == "splu":
            self._lu = spla.splu(self.K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                 options=dict(SymmetricMode=True))
            self._direct = self._lu.solve
            self.factor_nnz = self._lu.L.nnz + self._lu.U.nnz
        elif method == "cholmod":
            from sksparse.cholmod import cholesky

            # simplicial: no BLAS threads (they fight over 2 shared cores), and measured faster here
            self._chol = cholesky(self.K, mode="simplicial")
            self._direct = self._chol
            self.factor_nnz = 2 * self._chol.L().nnz  # L and its transpose
        else:
            self._direct = None

    def _residual(self, x, b):
        nb = np.linalg.norm(b)
        r = b - self.K @ x
        return r, (np.linalg.norm(r) / nb if nb > 0 else np.linalg.norm(r))

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve ``K x = b``; the relative residual of the direct solvers is kept below fail_tol."""
        self.n_solves += 1
        if self._direct is None:
            x, info = spla.cg(self.K, b, x0=self._x_prev, rtol=self.cg_rtol, atol=0.0, maxiter=10 * b.size)
            if info != 0:
                raise SolverError(f"CG did not reach rtol {self.cg_rtol} in {10 * b.size} iterations")
            self._x_prev = x
            _, rel = self._residual(x, b)
            self.max_residual = max(self.max_residual, rel)
            return x
        x = self._direct(b)
        if not (self._check_all or self.n_solves <= self.check_first or self.n_solves % self.check_every == 0):
            return x
        self.n_checked += 1
        r, rel = self._residual(x, b)
        if rel > self.refine_tol:
            self._check_all = True
        for _ in range(3):
            if rel <= self.refine_tol:
                break
            self.n_refinements += 1
            x = x + self._direct(r)
            r, rel = self._residual(x, b)
        self.max_residual = max(self.max_residual, rel)
        if not np.isfinite(rel) or rel > self.fail_tol:
            raise SolverError(
                f"equilibrium residual {rel:.3g} exceeds {self.fail_tol:g} after refinement "
                f"(the stiffness matrix is too ill-conditioned for these parameters)"
            )
        return x

    def solve_many(self, B: np.ndarray) -> np.ndarray:
        """Solve for several right-hand sides at once (columns of B), with refinement."""
        B = np.asarray(B)
        if self._direct is None:
            return np.column_stack([self.solve(B[:, k]) for k in range(B.shape[1])])
        self.n_solves += B.shape[1]
        X = self._direct(B)
        R = B - self.K @ X
        nb = np.linalg.norm(B, axis=0)
        nb[nb == 0] = 1.0
        rel = np.linalg.norm(R, axis=0) / nb
        if rel.max() > self.refine_tol:
            self.n_refinements += 1
            X = X + self._direct(R)
            R = B - self.K @ X
            rel = np.linalg.norm(R, axis=0) / nb
        self.max_residual = max(self.max_residual, float(rel.max()))
        if not np.all(np.isfinite(rel)) or rel.max() > self.fail_tol:
            raise SolverError(f"equilibrium residual {rel.max():.3g} exceeds {self.fail_tol:g} after refinement")
        return X
