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


def test_solver_refines_or_stops_when_round_off_grows():
    """The solver checks every residual: a badly scaled system is refined or refused, never
    returned silently wrong."""
    import scipy.sparse as sp

    from linmodel.solver import LinearSolver, SolverError

    n = 50
    K = sp.diags(np.r_[np.ones(n - 1), 1e-18]).tocsc()  # numerically singular
    lin = LinearSolver(K, fail_tol=1e-9)
    b = np.ones(n)
    try:
        x = lin.solve(b)
    except SolverError as e:
        assert "residual" in str(e)
    else:
        assert np.linalg.norm(K @ x - b) / np.linalg.norm(b) < 1e-9
