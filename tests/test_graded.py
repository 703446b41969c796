"""The graded loop: its grid, its parameters, its onset, history and snapshots. That it buys the
fine loop's accuracy at the outputs for a fraction of the solves is example 4's test."""
import numpy as np
import pytest

from linmodel import Scene, SceneError, simulate
from linmodel.graded import graded_grid


def test_graded_grid_lands_on_every_target_and_shrinks_toward_it():
    H, c, hmin = 0.1, 0.05, 1e-4
    targets = [3.0, 3.05, 5.0, 20.0]
    g = graded_grid(2.2, targets, H, c, hmin)
    assert g[0] == 2.2 and g[-1] == 20.0
    assert all(t in g for t in targets)
    h = np.diff(g)
    assert np.all(h > 0.5 * hmin - 1e-12) and np.all(h <= H * (1 + 1e-12) + 0.5 * hmin)
    nxt = np.array([min(t for t in targets if t >= x) for x in g[1:]])  # target each step heads to
    dist = nxt - g[:-1]
    # away from landings every step is min(H, max(hmin, c * distance))
    free = (g[1:] != nxt)
    np.testing.assert_allclose(h[free], np.minimum(H, np.maximum(hmin, c * dist[free])), rtol=1e-9, atol=1e-12)
    # and the approach is geometric: about log(H / hmin) / c steps per target, not H / hmin
    assert g.size < (20.0 - 2.2) / H + len(targets) * (np.log(H / hmin) / c + 2)


@pytest.mark.parametrize("kw,msg", [(dict(grading=0.0), "grading"), (dict(dtheta_min=1.0), "dtheta_min"),
                                    (dict(grading=float("nan")), "grading must be finite")])
def test_graded_loop_rejects_bad_parameters(kw, msg):
    with pytest.raises(SceneError, match=msg):
        simulate(Scene(L=6), theta_end=3, dtheta=0.1, method="graded", **kw)


def _field(r, th):
    s = r.state(th)
    return (s.Psi - r.Psi0)[r.ops.lat.is_eta]


def test_graded_onset_is_within_dtheta_min_of_the_exact_one():
    """The grid starts at the closed-form onset and steps dtheta_min off it. (Accuracy at the
    outputs against a fine run and against uniform steps: tests/test_examples.py, example 4.)"""
    r = simulate(Scene(L=20), theta_end=4, dtheta=0.5, method="graded", dtheta_min=1e-4)
    assert 0 < r.onset_theta - r.onset_theta_exact <= 1e-4 + 1e-12


def test_graded_loop_writes_history_on_its_grid_and_closed_form_before_onset():
    r = simulate(Scene(L=16), theta_end=6, dtheta=0.1, method="graded", snapshots=[1.0, 6.0])
    h = r.history
    assert h.theta.iloc[0] == 0 and h.theta.iloc[-1] == 6.0
    assert np.all(np.diff(h.theta) > 0)
    before = h[h.theta < r.onset_theta_exact]
    assert np.allclose(before.theta / 0.05, np.round(before.theta / 0.05))  # the 0.05 grid
    assert (before.total_slip == 0).all() and (h.total_slip.iloc[-1] > 0)
    assert r.state(6.0).theta == 6.0
    with pytest.raises(KeyError, match="no snapshot at theta = 5.9"):
        r.state(5.9)  # within a coarse step of 6, but not a snapshot


@pytest.mark.parametrize("grid", [[], [1.0, 0.5], [0.5, float("nan")], [-1.0, 1.0]])
def test_loop_on_grid_rejects_bad_grids(grid):
    from linmodel.graded import loop_on_grid

    with pytest.raises(SceneError, match="grid must be"):
        loop_on_grid(Scene(L=6), grid)
