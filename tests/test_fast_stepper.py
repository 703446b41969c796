"""The fast stepper's bookkeeping: response columns exact, stored without copies, the tile
bound of the certificate a true bound, and every shortcut giving the direct loop's states."""
import numpy as np
import pytest

from linmodel import Scene, simulate
from linmodel.operators import build_operators
from linmodel.solver import LinearSolver
from linmodel.steploop import add_columns
from linmodel.stepping import FastStepper, ResponseCache, StepContext


def _ctx(L=20):
    ops = build_operators(Scene(L=L))
    return StepContext(ops, LinearSolver(ops.K, "splu"), 1e-3)


def _column(ctx, c):
    """d[N; T]/dPsi_c from two full solves (finite difference is exact: the map is affine)."""
    Psi = np.zeros(ctx.nc)
    _, N0, T0 = ctx.solve_state(0.0, Psi)
    Psi[c] = 1.0
    _, N1, T1 = ctx.solve_state(0.0, Psi)
    return np.concatenate([N1 - N0, T1 - T0])


def test_response_columns_match_full_solves_across_block_boundaries():
    ctx = _ctx()
    cache = ResponseCache(ctx)
    rng = np.random.default_rng(1)
    batches = [rng.choice(ctx.nc, size=n, replace=False) for n in (50, 30, 70)]  # crosses 64, 128
    first = None
    for b in batches:
        cache.ensure(b)
        first = cache.blocks[0] if first is None else first
    assert cache.blocks[0] is first  # earlier blocks are never regrown or copied
    allc = np.unique(np.concatenate(batches))
    assert cache.n == allc.size and cache.n_solves == allc.size
    pick = allc[[0, 63, 64, 65, allc.size - 1]]
    p = cache.ensure(pick)
    rows = np.arange(2 * ctx.nc)
    G = cache.gather(rows, p)
    for k, c in enumerate(pick):
        ref = _column(ctx, c)
        np.testing.assert_allclose(G[:, k], ref, atol=1e-10 * np.abs(ref).max())
    w = rng.standard_normal(pick.size)
    np.testing.assert_allclose(cache.matvec(p, w, add_columns), G @ w, rtol=1e-12, atol=1e-14)


def test_tile_maxima_bound_every_contact_of_their_tile_and_are_attained():
    ctx = _ctx()
    cache = ResponseCache(ctx)
    cs = np.array([3, 100, 250, ctx.nc - 1])
    p = cache.ensure(cs)
    G = cache.gather(np.arange(2 * ctx.nc), p)
    nc = ctx.nc
    v = ctx.mu * np.abs(G[:nc]) + ctx.kt * np.abs(G[nc:])
    Wr = cache.W[p][:, cache.tile_of].T  # tile bound at every contact
    assert np.all(v <= Wr)
    for t in range(cache.n_tiles):
        in_t = cache.tile_of == t
        np.testing.assert_array_equal(v[in_t].max(axis=0), cache.W[p, t])


def test_resolving_many_slips_gives_the_direct_loop_states(monkeypatch):
    """With the re-solve shortcut taken at every sync, the fast loop is still the paper loop."""
    scene = Scene(L=24)
    kw = dict(theta_end=5, dtheta=1e-3, snapshots=[3.5, 5])
    a = simulate(scene, method="direct", **kw)
    plain = simulate(scene, method="fast", **kw)
    monkeypatch.setattr(FastStepper, "resolve_above", 0)
    b = simulate(scene, method="fast", **kw)
    assert b.summary["stepper"] == "fast"
    assert b.summary["solves"] > plain.summary["solves"]  # the shortcut was taken
    for th in (3.5, 5):
        sa, sb = a.state(th), b.state(th)
        assert np.array_equal(sa.slipped, sb.slipped)
        d = np.abs(sa.Psi - sb.Psi).max() / np.abs(sa.Psi - a.Psi0).max()
        assert d < 1e-8


def test_fast_method_below_six_steps_per_sync_dispatches_to_the_direct_loop():
    """Below 6 steps per sync method='fast' runs the direct loop itself (one solve per step), so
    its output is bit for bit that of method='direct'. That the fast stepper, forced onto such a
    grid, is still the paper loop: test_certificate.py."""
    scene = Scene(L=16)
    kw = dict(theta_end=4, dtheta=0.01, snapshots=[4])
    a = simulate(scene, method="direct", **kw)
    b = simulate(scene, method="fast", **kw)
    assert b.summary["stepper"] == "direct" and a.summary["stepper"] == "direct"
    assert np.array_equal(a.state(4).Psi, b.state(4).Psi)
    assert np.array_equal(a.history.to_numpy(), b.history.to_numpy())


def test_cholmod_gives_the_splu_states_in_the_deterministic_window():
    from linmodel.solver import have_cholmod

    if not have_cholmod():
        pytest.skip("scikit-sparse is not installed (make setup-cholmod); solver='cholmod' is optional")
    scene = Scene(L=24)
    kw = dict(theta_end=5, dtheta=1e-3, snapshots=[5])
    a = simulate(scene, solver="splu", **kw)
    b = simulate(scene, solver="cholmod", **kw)
    assert b.summary["solver"] == "cholmod" and b.summary["max_equilibrium_residual"] < 1e-9
    assert np.array_equal(a.state(5).slipped, b.state(5).slipped)
    fa, fb = (r.state(5).Psi - r.Psi0 for r in (a, b))
    assert np.linalg.norm(fa - fb) / np.linalg.norm(fa) < 1e-8


def test_cholmod_missing_is_a_clear_error(monkeypatch):
    import linmodel.solver as solver
    from linmodel.solver import SolverError

    monkeypatch.setattr(solver, "have_cholmod", lambda: False)
    ops = build_operators(Scene(L=6))
    with pytest.raises(SolverError, match="scikit-sparse"):
        solver.LinearSolver(ops.K, "cholmod")
