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
    """A run and its slip sequence: theta -> sorted contacts broken at that step."""
    log = {}
    step = Recorder.step

    def logged(self, theta, info, hist, snap):
        log[round(theta, 12)] = tuple(sorted(int(c) for c in info["broken"]))
        return step(self, theta, info, hist, snap)

    made = []

    def stepper(ctx, F1, sync_every):
        st = FastStepper(ctx, F1, sync_every=sync_every, **({} if safety is None else dict(safety=safety)))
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
        scene = Scene(L=int(rng.integers(6, 14)), mu=float(rng.choice([0.05, 0.1, 0.2, 0.5, 1.0])),
                      kt=float(rng.choice([0.05, 0.1, 0.3, 1.0])), alpha0=float(rng.uniform(45, 80)),
                      phig=0.0)
        scene = Scene(**{**scene.to_dict(), "phig": float(rng.uniform(-0.8, 0.8) * scene.alpha0 / 2)})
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
