"""Numerical stress tests over the parameter ranges of issue 5 (small scenes; the large ones are
in benchmarks/bench_model.py --parts stress): every run either returns a result within the
stated tolerances or stops with a message that names the limit."""
import numpy as np
import pytest

from linmodel import Scene, SceneError, simulate

RESIDUAL_TOL = 1e-9  # relative equilibrium residual of every solve
COULOMB_TOL = 1e-12  # largest k_t |T| + mu N after an update, in m g
CASES = [dict(kt=1e-6), dict(kt=1.0), dict(mu=1e-3), dict(mu=10.0), dict(alpha0=45.0), dict(alpha0=85.0),
         dict(phig=-29.0), dict(phig=29.0), dict(alpha0=85.0, phig=40.0), dict(L=2)]


@pytest.mark.parametrize("params", CASES, ids=lambda p: ",".join(f"{k}={v}" for k, v in p.items()))
def test_extreme_parameters_stay_within_tolerances(params):
    scene = Scene(**{**dict(L=14), **params})
    res = simulate(scene, theta_end=20, dtheta=1e-2, snapshots=[20])
    s = res.summary
    assert s["max_equilibrium_residual"] < RESIDUAL_TOL
    assert s["max_coulomb_violation"] <= COULOMB_TOL  # k_t |T| + mu N, in m g: round-off only
    assert np.all(np.isfinite(res.state(20).Psi))
    if s["onset_theta"] is not None:
        assert s["onset_theta_exact"] < s["onset_theta"] <= s["onset_theta_exact"] + 1e-2 + 1e-12


def test_large_dtheta_is_stable_and_still_first_order_onset():
    res = simulate(Scene(L=20), theta_end=20, dtheta=0.1, snapshots=[20], method="direct")
    assert res.summary["max_equilibrium_residual"] < RESIDUAL_TOL
    assert res.onset_theta - res.onset_theta_exact <= 0.1 + 1e-12


@pytest.mark.parametrize("params,msg", [(dict(phig=31.0), "phig must satisfy"), (dict(alpha0=5.0), "alpha0 must be in"),
                                        (dict(kt=0.0), r"kt must be in \(0, ")])
def test_out_of_range_parameters_stop_with_a_named_limit(params, msg):
    with pytest.raises(SceneError, match=msg):
        Scene(**params)


def _hilbert(m):
    import scipy.sparse as sp

    i = np.arange(m)
    return sp.csc_matrix(1.0 / (i[:, None] + i[None, :] + 1))


def test_solver_refines_an_ill_conditioned_solve_to_within_tolerance():
    """Hilbert matrix of order 8 (condition 1.5e10): the first solve misses 1e-12, refinement
    brings the residual, measured here, below the 1e-9 the solver promises."""
    from linmodel.solver import LinearSolver

    K, b = _hilbert(8), np.ones(8)
    lin = LinearSolver(K, fail_tol=1e-9)
    x = lin.solve(b)
    assert lin.n_refinements >= 1
    rel = np.linalg.norm(K @ x - b) / np.linalg.norm(b)
    assert rel < 1e-9 and rel == pytest.approx(lin.max_residual, rel=1e-6)


def test_solver_refuses_a_solve_that_refinement_cannot_fix():
    """Hilbert matrix of order 16 (condition 1e18, beyond double precision): a named error after
    the refinement steps, never a silently wrong answer."""
    from linmodel.solver import LinearSolver, SolverError

    lin = LinearSolver(_hilbert(16), fail_tol=1e-9)
    with pytest.raises(SolverError, match="residual .* exceeds 1e-09 after refinement"):
        lin.solve(np.ones(16))
    assert lin.n_refinements == 3
