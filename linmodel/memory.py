"""How much memory a scene needs, how much the machine gives, and a refusal with both numbers
before a run that could not finish (instead of a MemoryError deep inside a factorization)."""
from __future__ import annotations

import resource

from .scene import SceneError

# SuperLU's factor of the reduced stiffness (benchmarks/results/bench_solvers.csv): 1.36e6
# non-zeros at L = 100 (14,949 unknowns), 2.36e7 at L = 300 (134,849): about 91 per unknown
# growing as unknowns^0.3, and about 32 bytes per non-zero at the factorization's peak.
FACTOR_NNZ_PER_UNKNOWN = 91.0
FACTOR_REF_UNKNOWNS = 14949
FACTOR_GROWTH = 0.3
BYTES_PER_FACTOR_NNZ = 32.0
BYTES_PER_SITE = 2000.0  # operators, state vectors, tables
BASE_BYTES = 100e6  # the interpreter with numpy, scipy, pandas


class MemoryLimitError(SceneError):
    """A scene whose estimated memory exceeds what this machine (or this process) may use."""


def factorization_bytes(unknowns: float, sites: float) -> float:
    """Peak memory of assembling and factorizing a lattice problem of this many unknowns."""
    nnz = FACTOR_NNZ_PER_UNKNOWN * unknowns * (unknowns / FACTOR_REF_UNKNOWNS) ** FACTOR_GROWTH
    return BASE_BYTES + BYTES_PER_FACTOR_NNZ * nnz + BYTES_PER_SITE * sites


def estimate_bytes(scene) -> float:
    """Peak memory of a run's fixed part (operators and factorization; the fast stepper's
    response columns come on top and are checked as they grow)."""
    return factorization_bytes(3 * scene.n_sites, scene.n_sites)


def available_bytes() -> float:
    """What this process may still allocate: the machine's available memory, or the address
    space limit (ulimit -v) if that is lower."""
    avail = float("inf")
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = float(line.split()[1]) * 1024
                    break
    except OSError:
        pass
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        used = 0.0
        try:
            with open("/proc/self/status") as f:
                used = next(float(ln.split()[1]) * 1024 for ln in f if ln.startswith("VmSize:"))
        except (OSError, StopIteration):
            pass
        avail = min(avail, float(soft) - used)
    return avail


def check_memory(scene, force: bool = False, need: float | None = None, what: str | None = None):
    """MemoryLimitError naming the estimate (of the full model, or ``need`` bytes for ``what``) and
    the available memory, unless ``force``: before anything is allocated."""
    need = estimate_bytes(scene) if need is None else need
    have = available_bytes()
    if need > have and not force:
        raise MemoryLimitError(f"{what or f'L = {scene.L}'} needs about {need / 1e9:.3g} GB, this machine has "
                               f"{have / 1e9:.3g} GB available (pass force to try anyway)")
