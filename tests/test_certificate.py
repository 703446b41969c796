"""The fast stepper's certificate at work: scenes where it rejects intervals (rollbacks), and the
fast loop held there to the direct loop, slip by slip. Without rollbacks a broken certificate
would pass every other test: the candidate sets alone are then enough."""
import importlib

import numpy as np
import pytest

from linmodel import Scene, simulate
from linmodel.record import Recorder
from linmodel.stepping import FastStepper

simmod = importlib.import_module("linmodel.simulate")


def _run(monkeypatch, scene, method, safety=None, resolve_above=None, **kw):
    """A run and its slip sequence: theta -> sorted contacts broken at that step (``kw`` go to
    simulate, ``kernel`` among them)."""
    log = {}
    step = Recorder.step

    def logged(self, theta, info, hist, snap):
        log[round(theta, 12)] = tuple(sorted(int(c) for c in info["broken"]))
        return step(self, theta, info, hist, snap)

    made = []

    def stepper(ctx, F1, sync_every, **skw):
        st = FastStepper(ctx, F1, sync_every=sync_every, **skw, **({} if safety is None else dict(safety=safety)))
        made.append(st)
        return st

    with monkeypatch.context() as m:
        m.setattr(Recorder, "step", logged)
        m.setattr(simmod, "FastStepper", stepper)
        if resolve_above is not None:
            m.setattr(FastStepper, "resolve_above", resolve_above)
        res = simulate(scene, method=method, **kw)
    if made:
        assert res.summary["fast_rollbacks"] == made[0].n_rollbacks
    return res, log


def _held_to_direct(monkeypatch, scene, safety=None, resolve_above=None, **kw):
    """Fast against direct: the same slips at every step and the same Psi at every snapshot.
    Returns the fast run's rollbacks."""
    a, la = _run(monkeypatch, scene, "direct", **kw)
    b, lb = _run(monkeypatch, scene, "fast", safety, resolve_above, **kw)
    assert b.summary["stepper"] == "fast"
    assert sum(map(len, la.values())) > 0, "nothing slipped: the scene tests nothing"
    assert la.keys() == lb.keys()
    differ = [th for th in la if la[th] != lb[th]]
    assert not differ, f"slip sequences differ at {len(differ)} steps, first theta = {differ[0]}"
    for th in kw["snapshots"]:
        sa, sb = a.state(th), b.state(th)
        scale = max(np.abs(sa.Psi - a.Psi0).max(), 1e-300)
        assert np.abs(sa.Psi - sb.Psi).max() <= 1e-9 * scale, th
    return b.summary["fast_rollbacks"]


# Scenes found by search (safety 3 is the default): low mu and high k_t let one slip move its
# neighbours' margins by more than the interval's drift; long syncs (history_dtheta / dtheta
# steps) let many slips pile up before the certificate runs. Without the certificate each of
# them really misses slips (measured with it switched off: Psi off by 0.2, 0.07, 9e-3, 2e-2).
ROLLBACK_SCENES = [
    ("low-mu-stiff-tangential", dict(L=11, mu=0.05, kt=1.0, alpha0=72.9, phig=-15.7),
     dict(dtheta=1e-3, history_dtheta=0.5, theta_end=0.6, snapshots=[0.3, 0.6]), 0.1, None),
    ("tilted-gravity-short-syncs", dict(L=10, mu=0.2, kt=0.1, alpha0=66.9, phig=24.6),
     dict(dtheta=2e-3, history_dtheta=0.2, theta_end=1.44, snapshots=[0.75, 1.44]), 0.3, None),
    ("paper-kt-mu0.1", dict(L=16, mu=0.1), dict(dtheta=1e-3, history_dtheta=0.5, theta_end=6.0,
                                               snapshots=[3.0, 6.0]), 0.3, None),
    ("many-slips-resolved", dict(L=14, mu=0.5, kt=1.0, alpha0=78.0, phig=-8.4),
     dict(dtheta=5e-4, history_dtheta=0.2, theta_end=1.56, snapshots=[0.85, 1.56]), 0.1, 0),
    ("default-safety-long-syncs", dict(L=11, mu=0.02, kt=0.3, alpha0=58.0, phig=4.9),
     dict(dtheta=1e-3, history_dtheta=1.0, theta_end=1.139, snapshots=[1.139]), None, None),
]


@pytest.mark.parametrize("name,scene,run,safety,resolve_above", ROLLBACK_SCENES, ids=[c[0] for c in ROLLBACK_SCENES])
def test_certificate_rolls_back_and_the_fast_loop_keeps_the_direct_slip_sequence(
        monkeypatch, name, scene, run, safety, resolve_above):
    rollbacks = _held_to_direct(monkeypatch, Scene(**scene), safety, resolve_above, **run)
    assert rollbacks > 0, "the certificate never rejected an interval here: the test would be blind"


def test_fast_loop_equals_direct_loop_on_random_small_scenes(monkeypatch):
    """Seeded random scenes (L, mu, k_t, alpha0, phi_g, dtheta, sync interval, safety), each from
    just before its onset to past it; the certificate must reject somewhere in the ensemble."""
    rng = np.random.default_rng(2024)
    total_rollbacks, ran = 0, 0
    for _ in range(16):
        dtheta = float(rng.choice([5e-4, 1e-3, 2e-3]))
        L = int(rng.integers(6, 14))
        mu, kt = float(rng.choice([0.05, 0.1, 0.2, 0.5, 1.0])), float(rng.choice([0.05, 0.1, 0.3, 1.0]))
        alpha0 = float(rng.uniform(45, 80))
        scene = Scene(L=L, mu=mu, kt=kt, alpha0=alpha0, phig=float(rng.uniform(-0.8, 0.8) * alpha0 / 2))
        onset = simulate(scene, theta_end=0).onset_theta_exact
        end = round((onset + 1.0) / dtheta) * dtheta
        mid = round((onset + 0.4) / dtheta) * dtheta
        safety = float(rng.choice([0.1, 0.3, 1.0, 3.0]))
        hist = float(rng.choice([0.02, 0.05, 0.2, 0.5]))
        total_rollbacks += _held_to_direct(monkeypatch, scene, safety, dtheta=dtheta, history_dtheta=hist,
                                           theta_end=end, snapshots=[mid, end])
        ran += 1
    assert ran == 16 and total_rollbacks >= 20


def test_fast_stepper_forced_onto_coarse_steps_equals_the_direct_loop(monkeypatch):
    """Below 6 steps per sync the fast method hands over to the direct loop; the fast stepper
    itself, forced to run there (5 steps per sync), must still be the paper loop."""
    monkeypatch.setattr(simmod, "FAST_MIN_STEPS_PER_SYNC", 1)
    kw = dict(theta_end=4, dtheta=0.01, snapshots=[2.5, 4])
    _held_to_direct(monkeypatch, Scene(L=16), **kw)


def _reference_interval(F, F1, M, sgn, mu, kt, dtheta, steps):
    """The paper loop on contact forces with every contact checked at every step: ``F`` the
    equilibrium forces [N; T] at the first step, ``M`` every contact's response to a unit slip."""
    from linmodel.coulomb import slip_update

    nc = sgn.size
    F, out, slip = F.copy(), [], np.zeros(nc)
    for _ in range(steps):
        broken, dPsi, _ = slip_update(F[:nc], F[nc:], sgn, mu, kt)
        out.append(tuple(np.flatnonzero(broken)))
        slip += np.abs(dPsi)
        F = F + M @ dPsi + dtheta * F1
    return out, F, slip


def test_certificate_rejects_an_interval_where_slips_push_an_unwatched_contact_past_its_limit():
    """A hand-built interval: contact A is driven past its limit at every step and slips; contact B,
    far from its limit at the start and so not watched, is pushed over it by A's slips alone
    (nothing else moves). Its margin is set between the push it gets and half the certificate's
    bound on it, so only a certificate with its full bound rejects the interval and redoes it with
    B watched; the slip sequence must be that of checking every contact at every step."""
    from linmodel.operators import build_operators
    from linmodel.solver import LinearSolver
    from linmodel.stepping import StepContext

    scene = Scene(L=6, mu=0.5, kt=0.5)
    ops = build_operators(scene)
    ctx = StepContext(ops, LinearSolver(ops.K), 1e-3)
    nc, mu, kt, steps = ctx.nc, scene.mu, scene.kt, 40
    zero = np.zeros(nc)
    _, N0, T0 = ctx.solve_state(0.0, zero)
    M = np.empty((2 * nc, nc))
    for c in range(nc):  # every response column from two solves (the map is affine)
        _, N1, T1 = ctx.solve_state(0.0, np.eye(nc)[c])
        M[:, c] = np.r_[N1 - N0, T1 - T0]
    A = ops.lat.contact_id(2, 2, "eta")
    F = np.r_[-np.ones(nc), np.zeros(nc)]
    F[nc + A] = mu / kt  # A exactly on its limit at the sync: not broken there, broken after
    F1 = np.zeros(2 * nc)
    F1[nc + A] = 1.0  # only A's T is driven
    events, F_end, slip = _reference_interval(F, F1, M, ops.sgn, mu, kt, ctx.dtheta, steps)
    assert all(e == (A,) for e in events[1:]) and events[0] == ()
    # what A's slips did to everyone else's margin, and the certificate's bound on it
    push_N, push_T = F_end[:nc] - F[:nc], F_end[nc:] - F[nc:]
    bound = (mu * np.abs(M[:nc, A]) + kt * np.abs(M[nc:, A])) * slip[A]
    push = mu * push_N + kt * np.abs(push_T)  # margin lost by a contact whose T grows with it
    # B among the contacts A's slip reaches at all: a zero response (bound 0, push 0) has no ratio,
    # and a 0/0 left in the division would be NaN, which argmax picks first
    reached = bound > 1e-9 * bound.max()
    reached[A] = False
    ratio = np.full(nc, -np.inf)
    ratio[reached] = push[reached] / bound[reached]
    B = int(np.argmax(ratio))
    assert reached[B] and push[B] > 0.6 * bound[B]
    F[nc + B] = np.sign(push_T[B]) * 1e-3  # T_B grows under the push
    F[B] = -(0.5 * (push[B] + 0.5 * bound[B]) + kt * 1e-3) / mu  # margin between half bound and push
    events, _, _ = _reference_interval(F, F1, M, ops.sgn, mu, kt, ctx.dtheta, steps)
    assert any(B in e for e in events), "B must really break in the interval"

    ctx.solve_state = lambda theta, Psi: (np.zeros(3 * ops.lat.n_sites), F[:nc].copy(), F[nc:].copy())
    st = FastStepper(ctx, F1, sync_every=steps)
    log = {}
    st.run(0, steps - 1, zero.copy(), lambda k, info: log.__setitem__(k, tuple(sorted(int(c) for c in info["broken"]))))
    assert st.n_rollbacks >= 1
    assert [log[k] for k in range(steps)] == events


def _hand_system(mu, kt, M, sgn):
    """A three-contact stand-in for a scene whose response columns are the hand-chosen ``M``
    (``M[:, c]`` = d[N; T]/dPsi_c, the direct ``sgn Psi`` term of T included), so that what the
    fast stepper does can be followed on paper. The response cache solves ``I x = e_c`` through
    identity operators and gets ``M[:, c]`` back (less the direct term, which it adds itself)."""
    import types

    import scipy.sparse as sp

    nc = sgn.size
    Mq = M.copy()
    Mq[nc + np.arange(nc), np.arange(nc)] -= sgn
    eye = sp.identity(nc, format="csr")
    zero = sp.csr_matrix((nc, nc))
    lat = types.SimpleNamespace(n_contacts=nc, contact_ij=lambda: (np.arange(nc), np.zeros(nc, np.int64)))
    ops = types.SimpleNamespace(lat=lat, scene=types.SimpleNamespace(mu=mu, kt=kt), sgn=sgn,
                                Bpsi=eye.tocsc(), P=sp.identity(2 * nc, format="csr"),
                                BN=sp.hstack([eye, zero]).tocsr(), BT=sp.hstack([zero, eye]).tocsr())
    solver = types.SimpleNamespace(solve_many=lambda B: Mq @ B)
    return ops, solver


def test_certificate_catches_a_large_push_and_the_slips_are_those_computed_by_hand():
    """Contacts A, B, C with mu = k_t = 1/2 (so the limit is -N) and dtheta = 2^-10, in binary
    fractions so that every sum below is exact. A starts on its limit (T = 1, N = -1) and is the
    only contact driven (dT_A/dtheta = 1); a slip of A gives back exactly what it took
    (dT_A/dPsi_A = 1) and raises T_B by 2 per unit |slip| (dT_B/dPsi_A = -2). By hand: A slips
    -2^-10 at every step from step 1 on, so T_B = (k - 1) 2^-9 at step k; with N_B = -25.5 2^-9,
    B first breaks at step 27 (26 2^-9 > 25.5 2^-9, slip -0.5 2^-9) and then every step (-2^-9).
    Over 40 steps the push on B's margin, k_t 2 x 38 2^-10 = 0.037, is 1.5 times the margin it
    started with, 0.0249, and B is not watched at first (nothing drives it): only the certificate
    can find it. C (N = -1, untouched) must never be watched into a slip."""
    from linmodel.stepping import StepContext

    mu = kt = 0.5
    dtheta, steps = 2.0 ** -10, 40
    A, B, C = 0, 1, 2
    sgn = np.ones(3)
    M = np.zeros((6, 3))
    M[3 + A, A] = 1.0
    M[3 + B, A] = -2.0
    M[3 + B, B] = 1.0
    M[3 + C, C] = 1.0
    ops, solver = _hand_system(mu, kt, M, sgn)
    N = np.array([-1.0, -25.5 * 2.0 ** -9, -1.0])
    T = np.array([1.0, 0.0, 0.0])
    F1 = np.array([0.0, 0, 0, 1.0, 0, 0])

    expected = [()] + [(A,)] * 26 + [(A, B)] * 13
    Psi_expected = np.array([-39 * dtheta, -(0.5 + 12) * 2.0 ** -9, 0.0])
    margin_B = -N[B] * kt  # k_t (lim - |T|) with T_B = 0
    push_B = kt * 2 * 38 * dtheta
    assert push_B > 1.4 * margin_B  # the case is what the docstring says

    ctx = StepContext(ops, solver, dtheta)
    ctx.solve_state = lambda theta, Psi: (np.zeros(1), N.copy(), T.copy())
    st = FastStepper(ctx, F1, sync_every=steps)
    log = {}
    Psi = st.run(0, steps - 1, np.zeros(3),
                 lambda k, info: log.__setitem__(k, tuple(sorted(int(c) for c in info["broken"]))))
    assert st.n_rollbacks >= 1
    assert [log[k] for k in range(steps)] == expected
    assert np.array_equal(Psi, Psi_expected)
