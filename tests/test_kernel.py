"""The compiled candidate loop (linmodel.kernel) against its references: eq. 14's twin against
the NumPy rule, the step loop against the NumPy path (linmodel.steploop) bit for bit, and whole
runs of both paths on the fast-stepper scenes, forced rollbacks included. The NumPy path's own
arithmetic is held to an explicit running sum, so the shared contract does not rest on numba."""
import numpy as np
import pytest
from test_certificate import ROLLBACK_SCENES, _run

from linmodel import Scene, SceneError, simulate, steploop
from linmodel.coulomb import broken_contacts
from linmodel.operators import build_operators
from linmodel.solver import LinearSolver
from linmodel.steploop import DONE, LOG_FULL, NEED_COLUMNS, CandidateBlock, choose_kernel, have_numba, numpy_steps
from linmodel.stepping import ResponseCache, StepContext

needs_numba = pytest.mark.skipif(not have_numba(), reason="numba is not installed (pip install '.[kernel]'): "
                                                          "only the NumPy path runs, there is nothing to compare")


def _eq14_inputs(rng, n, mu, kt):
    """N and T with every case eq. 14 distinguishes: compression, tension, N = +-0, T on the
    limit exactly (a tie: not broken), one ulp above it, T = +-0, both signs of T."""
    N = -rng.uniform(0, 2, n)
    N[rng.random(n) < 0.15] *= -1  # tension
    N[rng.random(n) < 0.05] = 0.0
    N[rng.random(n) < 0.05] = -0.0
    lim = np.maximum(-mu * N, 0.0) / kt
    T = rng.choice([-1.0, 1.0], n) * lim * rng.uniform(0.5, 1.5, n)
    tie = rng.random(n) < 0.15
    T[tie] = np.copysign(lim[tie], rng.choice([-1.0, 1.0], tie.sum()))
    up = rng.random(n) < 0.1
    T[up] = np.nextafter(T[up], np.copysign(np.inf, T[up]))
    T[rng.random(n) < 0.05] = 0.0
    T[rng.random(n) < 0.05] = -0.0
    return N, T, rng.choice([-1.0, 1.0], n)


@needs_numba
@pytest.mark.parametrize("mu,kt", [(0.5, 0.1), (0.1, 1.0), (0.0, 0.3)])
def test_compiled_eq14_twin_gives_the_numpy_rule_bit_for_bit_with_ties_zeros_and_tension(mu, kt):
    from linmodel.kernel import broken_contacts_nb  # numba: optional, imported where it is there

    rng = np.random.default_rng(14)
    ties = 0
    for n in (1, 3, 8, 17, 64, 1001):  # NumPy's vector loops and their scalar tails
        N, T, sgn = _eq14_inputs(rng, n, mu, kt)
        loc_ref, T_ref, d_ref = broken_contacts(N, T, sgn, mu, kt)
        loc, Tn, d = np.empty(n, np.int64), np.empty(n), np.empty(n)
        m = broken_contacts_nb(N, T, sgn, mu, kt, loc, Tn, d)
        assert np.array_equal(loc[:m], loc_ref)
        assert np.array_equal(Tn[:m].view(np.int64), T_ref.view(np.int64))  # signed zeros too
        assert np.array_equal(d[:m].view(np.int64), d_ref.view(np.int64))
        lim = np.maximum(-mu * N, 0.0) / kt
        ties += int(np.sum((np.abs(T) == lim) & (lim > 0)))
    assert ties > 0 or mu == 0


def _column_sum_by_hand(FC, MHt, cols, d):
    """The shared arithmetic written out: one broken contact after the other."""
    out = FC.copy()
    for c, dc in zip(cols, d):
        out = out + MHt[c] * dc
    return out


def test_numpy_path_adds_the_columns_as_a_running_sum_across_its_chunks():
    rng = np.random.default_rng(3)
    MHt = rng.standard_normal((300, 50)) * 10.0 ** rng.integers(-8, 3, (300, 1))
    cols = rng.choice(300, 2 * steploop.CHUNK + 7, replace=False)
    d = rng.standard_normal(cols.size)
    FC = rng.standard_normal(50)
    ref = _column_sum_by_hand(FC, MHt, cols, d)
    steploop.add_columns(FC, MHt, cols, d)
    assert np.array_equal(FC, ref)


@needs_numba
def test_compiled_column_update_is_the_same_running_sum():
    from linmodel.kernel import add_columns  # numba: optional

    rng = np.random.default_rng(4)
    for n in (0, 1, 3, 4, 5, 131):  # four columns per pass and the rest
        MHt = rng.standard_normal((140, 37)) * 10.0 ** rng.integers(-8, 3, (140, 1))
        locH = rng.permutation(140)
        loc = np.sort(rng.choice(140, n, replace=False))
        d = rng.standard_normal(140)
        FC = rng.standard_normal(37)
        ref = _column_sum_by_hand(FC, MHt, locH[loc], d[:n])
        add_columns(FC, MHt, locH[loc], d, n)
        assert np.array_equal(FC, ref)


def _loop_case(seed, nC=12, steps=40):
    """A random candidate system driven past its limits, so contacts break step after step."""
    rng = np.random.default_rng(seed)
    sgn = rng.choice([-1.0, 1.0], nC)
    N = -rng.uniform(0.5, 1.5, nC)
    lim, s = 0.5 * -N / 0.1, rng.choice([-1.0, 1.0], nC)  # mu = 0.5, kt = 0.1; T grows toward s lim
    FC = np.r_[N, s * lim * rng.uniform(0.6, 1.0, nC)]
    F1C = np.r_[rng.uniform(-1, 1, nC) * 1e-3, s * lim * rng.uniform(0.005, 0.03, nC)]
    MHt = rng.standard_normal((nC, 2 * nC)) * 0.05
    MHt[np.arange(nC), nC + np.arange(nC)] += 0.9 * sgn  # a slip takes back most of the excess
    return dict(FC=FC, F1C=F1C, sgnC=sgn, mu=0.5, kt=0.1, MHt=MHt,
                C=np.sort(rng.choice(100, nC, replace=False)), steps=steps)


def _drive(fn, case, have, log_size):
    """Run ``fn`` (numpy_steps or the kernel) over the case, with columns only for ``have`` at
    first and a log of ``log_size`` entries, answering NEED_COLUMNS and LOG_FULL like the
    driver does. Returns the final state and how often each status came back."""
    nC = case["sgnC"].size
    FC, Psi, absslip = case["FC"].copy(), np.zeros(100), np.zeros(nC)
    MHt = np.zeros_like(case["MHt"])
    locH = -np.ones(nC, np.int64)
    nh = 0
    for i in np.flatnonzero(have):
        MHt[nh], locH[i], nh = case["MHt"][i], nh, nh + 1
    ptr, idx = np.zeros(case["steps"] + 1, np.int64), np.empty(log_size, np.int64)
    loc, Tn, d = np.empty(nC, np.int64), np.empty(nC), np.empty(nC)
    seen = {NEED_COLUMNS: 0, LOG_FULL: 0}
    kk = 0
    while True:
        kk, status, n = fn(FC, case["F1C"], case["sgnC"], case["mu"], case["kt"], MHt, locH, case["C"], Psi,
                           absslip, kk, case["steps"], 0, ptr, idx, loc, Tn, d)
        if status == DONE:
            break
        seen[status] += 1
        if status == NEED_COLUMNS:
            for i in loc[:n][locH[loc[:n]] < 0]:
                MHt[nh], locH[i], nh = case["MHt"][i], nh, nh + 1
        else:
            idx = np.r_[idx, np.empty(max(n, idx.size), np.int64)]
    return dict(FC=FC, Psi=Psi, absslip=absslip, log=[tuple(idx[ptr[s]:ptr[s + 1]]) for s in range(case["steps"])],
                seen=seen)


def _same(a, b):
    return (all(np.array_equal(a[k], b[k]) for k in ("FC", "Psi", "absslip")) and a["log"] == b["log"])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_numpy_path_resumes_where_columns_or_log_space_ran_out_with_the_same_state(seed):
    case = _loop_case(seed)
    nC = case["sgnC"].size
    ref = _drive(numpy_steps, case, np.ones(nC, bool), 10_000)
    assert sum(map(len, ref["log"])) > 20, "the case must break contacts"
    short = _drive(numpy_steps, case, np.arange(nC) % 3 == 0, 4)
    assert short["seen"][NEED_COLUMNS] > 0 and short["seen"][LOG_FULL] > 0
    assert _same(ref, short)


@needs_numba
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kernel_steps_equal_numpy_steps_bit_for_bit_and_resume_the_same_way(seed):
    from linmodel.kernel import candidate_steps  # numba: optional

    case = _loop_case(seed)
    nC = case["sgnC"].size
    ref = _drive(numpy_steps, case, np.ones(nC, bool), 10_000)
    for have, size in ((np.ones(nC, bool), 10_000), (np.arange(nC) % 3 == 0, 4), (np.zeros(nC, bool), 1)):
        got = _drive(candidate_steps, case, have, size)
        assert _same(ref, got)
        if not have.all():
            assert got["seen"][NEED_COLUMNS] > 0 and got["seen"][LOG_FULL] > 0


def test_candidate_block_grows_without_moving_or_losing_columns():
    ops = build_operators(Scene(L=12))
    ctx = StepContext(ops, LinearSolver(ops.K), 1e-3)
    cache = ResponseCache(ctx)
    C = np.arange(0, ctx.nc, 3)
    rows = np.r_[C, C + ctx.nc]
    cache.ensure(C[:5])
    block = CandidateBlock(cache, rows, C)
    cap0 = block.MHt.shape[0]
    for start in range(5, C.size, 17):
        block.add(np.arange(start, min(start + 17, C.size)))
    assert block.MHt.shape[0] > cap0 and block.n == C.size
    ref = cache.gather(rows, cache.pos[C])  # M[rows][:, C], read from the cache's own blocks
    assert np.array_equal(block.MHt[block.locH].T, ref)


def test_kernel_choice_from_keyword_environment_and_what_is_installed(monkeypatch):
    monkeypatch.delenv("LINMODEL_KERNEL", raising=False)
    assert choose_kernel() == ("numba" if have_numba() else "numpy")
    monkeypatch.setenv("LINMODEL_KERNEL", "numpy")
    assert choose_kernel() == "numpy"
    assert choose_kernel("numpy") == "numpy"
    monkeypatch.setenv("LINMODEL_KERNEL", "cuda")
    with pytest.raises(ValueError, match="LINMODEL_KERNEL must be one of"):
        choose_kernel()
    with pytest.raises(SceneError, match="LINMODEL_KERNEL must be one of"):
        simulate(Scene(L=6), theta_end=1)
    monkeypatch.delenv("LINMODEL_KERNEL")
    with pytest.raises(SceneError, match="kernel must be one of"):
        simulate(Scene(L=6), theta_end=1, kernel="cuda")
    monkeypatch.setattr(steploop, "have_numba", lambda: False)  # as where numba is not installed
    assert choose_kernel() == "numpy"
    with pytest.raises(ImportError, match="needs numba"):
        choose_kernel("numba")
    res = simulate(Scene(L=10), theta_end=3, dtheta=1e-3)
    assert res.summary["stepper"] == "fast" and res.summary["kernel"] == "numpy"
    assert simulate(Scene(L=10), theta_end=3, dtheta=1e-3, method="direct").summary["kernel"] is None


# the fast-stepper tests' scenes (test_model_physics, test_fast_stepper) and the forced rollbacks
SCENES = [("paper-L30", dict(L=30), dict(theta_end=6, dtheta=5e-4, snapshots=[3, 4.5, 6]), None, None),
          ("paper-L24-resolved", dict(L=24), dict(theta_end=5, dtheta=1e-3, snapshots=[3.5, 5]), None, 0),
          ("mu0.1-L20", dict(L=20, mu=0.1), dict(theta_end=3, dtheta=5e-4, snapshots=[1.5, 3]), None, None)
          ] + ROLLBACK_SCENES


@needs_numba
@pytest.mark.parametrize("name,scene,run,safety,resolve_above", SCENES, ids=[c[0] for c in SCENES])
def test_kernel_and_numpy_paths_give_the_same_slips_at_every_step_and_the_same_states(
        monkeypatch, name, scene, run, safety, resolve_above):
    out = {}
    for kernel in ("numpy", "numba"):
        out[kernel] = _run(monkeypatch, Scene(**scene), "fast", safety, resolve_above, kernel=kernel, **run)
    (a, la), (b, lb) = out["numpy"], out["numba"]
    assert a.summary["kernel"] == "numpy" and b.summary["kernel"] == "numba"
    assert sum(map(len, la.values())) > 0, "nothing slipped: the scene tests nothing"
    assert la == lb  # the same contacts broken at every step
    assert a.onset_theta == b.onset_theta
    for key in ("fast_rollbacks", "fast_syncs", "fast_response_columns", "n_slipped_total"):
        assert a.summary[key] == b.summary[key], key
    if name in {c[0] for c in ROLLBACK_SCENES}:
        assert b.summary["fast_rollbacks"] > 0, "the certificate never rejected an interval: the test would be blind"
    for th in run["snapshots"]:
        sa, sb = a.state(th), b.state(th)
        assert np.array_equal(sa.slipped, sb.slipped)
        for f in ("Psi", "N", "T", "q"):
            x, y = getattr(sa, f), getattr(sb, f)
            assert np.abs(x - y).max() <= 1e-12 * max(np.abs(x).max(), 1e-300), (th, f)
    ha, hb = a.history.to_numpy(float), b.history.to_numpy(float)
    assert ha.shape == hb.shape and np.allclose(ha, hb, rtol=1e-12, atol=0)

