"""How much a run checks and how many threads it takes: the direct solver's residual checks
(first solves, then periodic, every solve after one needed refinement) and still catching a
factorization that fails; BLAS on one thread per run unless asked for more."""
import numpy as np
import pytest
import scipy.sparse as sp
from threadpoolctl import threadpool_info, threadpool_limits

from linmodel import Scene, simulate
from linmodel.solver import LinearSolver, SolverError
from linmodel.stepping import StepContext


def _spd(n=40, seed=0):
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, density=0.2, random_state=seed) + sp.identity(n) * n
    return (A + A.T).tocsc(), rng.standard_normal(n)


def test_direct_solver_checks_the_first_solves_then_one_in_check_every():
    K, b = _spd()
    lin = LinearSolver(K, check_first=3, check_every=5)
    for _ in range(20):
        lin.solve(b)
    # solves 1, 2, 3, then 5, 10, 15, 20
    assert lin.n_solves == 20 and lin.n_checked == 7
    assert 0 < lin.max_residual < 1e-13


def test_a_factorization_gone_bad_after_the_first_solves_is_caught_by_the_periodic_check():
    K, b = _spd()
    lin = LinearSolver(K, check_first=3, check_every=5)
    for _ in range(3):
        lin.solve(b)
    lin._direct = lambda r: np.ones_like(r)  # a broken factorization: refinement cannot fix it
    lin.solve(b)  # unchecked: solve 4
    with pytest.raises(SolverError, match="exceeds"):
        lin.solve(b)  # solve 5 is checked


def test_once_a_solve_needed_refinement_every_solve_is_checked_and_refined():
    K, b = _spd()
    lin = LinearSolver(K, check_first=1, check_every=3)
    lin.solve(b)
    exact = lin._direct
    lin._direct = lambda r: exact(r) * (1 + 1e-9)  # a little off: refinement repairs it
    def rel(x):
        return np.linalg.norm(K @ x - b) / np.linalg.norm(b)
    assert rel(lin.solve(b)) > 1e-10  # solve 2: unchecked, so not refined
    assert rel(lin.solve(b)) < 1e-12  # solve 3: checked, refined
    assert lin.n_refinements >= 1 and lin.n_checked == 2
    for _ in range(2):  # solves 4 and 5 would be unchecked, but refinement was needed once
        assert rel(lin.solve(b)) < 1e-12
    assert lin.n_checked == 4


def _blas_threads():
    return sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})


def test_a_run_uses_one_blas_thread_by_default_and_gives_the_caller_its_threads_back(monkeypatch):
    seen = []
    solve = StepContext.solve_state

    def spy(self, theta, Psi):
        seen.append(_blas_threads())
        return solve(self, theta, Psi)

    monkeypatch.setattr(StepContext, "solve_state", spy)
    with threadpool_limits(2):
        if _blas_threads() != [2]:
            pytest.skip("BLAS here cannot be set to 2 threads: nothing to limit")
        simulate(Scene(L=10), theta_end=3, dtheta=1e-3)
        assert seen and all(s == [1] for s in seen)
        assert _blas_threads() == [2]
        seen.clear()
        simulate(Scene(L=10), theta_end=3, dtheta=1e-3, threads=None)  # left alone
        assert seen and all(s == [2] for s in seen)
