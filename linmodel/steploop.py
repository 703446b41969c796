"""The fast stepper's loop between two syncs on its candidate contacts: the state it works on
(the candidates' response block, the log of the contacts broken at each step) and its two
implementations, which give the same bits:

``numpy_steps``                 the NumPy reference, and the fallback without numba;
``linmodel.kernel``             the same loop compiled (numba).

Which one runs: ``kernel='numba'|'numpy'`` (``FastStepper``, ``simulate``), else the environment
variable ``LINMODEL_KERNEL``, else numba when it can be imported.

Both follow one arithmetic (the kernel's docstring): the forces of candidate row r take the
broken contacts' products in ascending contact order, each rounded on its own, then the drive.
A BLAS product would sum in an order of its own (blocked, fused), which the kernel could not
reproduce.
"""
from __future__ import annotations

import functools
import os

import numpy as np

from .coulomb import broken_contacts

KERNELS = ("numba", "numpy")
ENV = "LINMODEL_KERNEL"
DONE, NEED_COLUMNS, LOG_FULL = 0, 1, 2  # as linmodel.kernel's
CHUNK = 64  # broken columns per vectorized product in the NumPy path (a block that stays in cache)


@functools.lru_cache(maxsize=1)
def have_numba() -> bool:
    try:
        import numba  # noqa: F401  (optional: the compiled kernel)
    except ImportError:
        return False
    return True


def choose_kernel(kernel: str | None = None) -> str:
    """The kernel to run: the argument, else ``$LINMODEL_KERNEL``, else numba if importable."""
    name = kernel if kernel is not None else (os.environ.get(ENV) or None)
    if name is None:
        return "numba" if have_numba() else "numpy"
    if name not in KERNELS:
        src = "kernel" if kernel is not None else f"${ENV}"
        raise ValueError(f"{src} must be one of {KERNELS}, got {name!r}")
    if name == "numba" and not have_numba():
        raise ImportError("kernel 'numba' needs numba (pip install '.[kernel]'); use kernel='numpy'")
    return name


def functions(name: str):
    """``(steps, add, copy)``: ``numpy_steps`` or the compiled ``candidate_steps`` (same signature
    and contract), ``add_columns`` or its compiled twin, and the compiled column gather (None:
    NumPy's indexing)."""
    if name == "numpy":
        return numpy_steps, add_columns, None
    from . import kernel  # numba: heavy to import and optional

    return kernel.candidate_steps, kernel.add_columns_to, kernel.gather_rows


def add_columns(FC, MHt, cols, d):
    """``FC += sum_a MHt[cols[a]] d[a]`` in the shared order: a running sum down the broken
    contacts (``np.add.reduce`` along axis 0 adds row after row), carried from chunk to chunk."""
    for a in range(0, cols.size, CHUNK):
        blk = MHt[cols[a : a + CHUNK]]
        np.multiply(blk, d[a : a + CHUNK, None], out=blk)
        blk[0] += FC
        np.add.reduce(blk, axis=0, out=FC)


def numpy_steps(FC, F1C, sgnC, mu, kt, MHt, locH, C, Psi, absslip, kk, kend, k_first, ptr, idx, loc, T_new, dPsi):
    """The NumPy reference of ``linmodel.kernel.candidate_steps``: same arguments, same
    contract, same result bit for bit."""
    nC = sgnC.size
    N, T = FC[:nC], FC[nC:]
    at = int(ptr[kk - k_first])
    while kk < kend:
        lc, tn, d = broken_contacts(N, T, sgnC, mu, kt)
        n = lc.size
        if n:
            cols = locH[lc]
            if (cols < 0).any():
                loc[:n], T_new[:n], dPsi[:n] = lc, tn, d
                return kk, NEED_COLUMNS, n
            if at + n > idx.size:
                return kk, LOG_FULL, n
            g = C[lc]
            Psi[g] += d
            absslip[lc] += np.abs(d)
            idx[at : at + n] = g
            at += n
            add_columns(FC, MHt, cols, d)
        ptr[kk + 1 - k_first] = at
        FC += F1C
        kk += 1
    return kk, DONE, 0


class CandidateBlock:
    """Response columns of the candidates restricted to the candidate rows, as the rows of one
    C-ordered array ``MHt`` (so a column is contiguous), preallocated and grown geometrically;
    ``locH[i]``: the row of candidate i (-1: none yet)."""

    GROW = 1.5

    def __init__(self, cache, rows: np.ndarray, C: np.ndarray, copy=None):
        self.cache, self.rows, self.C, self.copy = cache, rows, C, copy
        posC = cache.pos[C]
        H = np.flatnonzero(posC >= 0)
        self.n = H.size
        self.MHt = np.empty((self.n + max(16, self.n // 4), rows.size))
        cache.gather_t(rows, posC[H], self.MHt[: self.n], copy)
        self.locH = -np.ones(C.size, dtype=np.int64)
        self.locH[H] = np.arange(self.n)

    def add(self, local: np.ndarray):
        """Columns for candidates ``local`` (solved by the cache where new)."""
        local = np.unique(local)
        p = self.cache.ensure(self.C[local])
        need = self.n + local.size
        if need > self.MHt.shape[0]:
            grown = np.empty((max(need, int(self.GROW * self.MHt.shape[0])), self.rows.size))
            grown[: self.n] = self.MHt[: self.n]
            self.MHt = grown
        self.cache.gather_t(self.rows, p, self.MHt[self.n : need], self.copy)
        self.locH[local] = np.arange(self.n, need)
        self.n = need


class SlipLog:
    """The contacts broken at each step of an interval, CSR-like: step ``k_first + s`` broke
    ``idx[ptr[s] : ptr[s + 1]]`` (global indices), grown geometrically."""

    def __init__(self, k_first: int, nsteps: int, guess: int):
        self.k_first = k_first
        self.ptr = np.zeros(nsteps + 1, dtype=np.int64)
        self.idx = np.empty(max(guess, 64), dtype=np.int64)

    def grow(self, more: int):
        idx = np.empty(max(2 * self.idx.size, self.idx.size + more), dtype=np.int64)
        idx[: self.idx.size] = self.idx
        self.idx = idx

    def used(self) -> int:
        return int(self.ptr[-1])

    def broken(self, k: int) -> np.ndarray:
        s = k - self.k_first
        return self.idx[self.ptr[s] : self.ptr[s + 1]]
