"""Zones followed from window to window (``linmodel.zones``), on slip fields drawn by hand: a zone
that grows along its axis, one that moves across it, one born beside them; and Sec. 3's width of
the region a moving zone leaves behind. Each expected number follows from the drawing."""
import numpy as np
import pytest

from linmodel.zones import link_zones, tracked_zone_measures, triangle_width, window_zones

L, H = 40, 1.0


def _grid():
    i, j = np.meshgrid(np.arange(L), np.arange(L), indexing="ij")
    keep = (i + j) <= L - 1  # the V's eta contacts have a depth L - 1 - i - j >= 0
    return i[keep], j[keep]


I, J = _grid()


def _field(cells):
    f = np.zeros(I.size)
    for (ii, jj) in cells:
        f[(I == ii) & (J == jj)] = 1.0
    return f


def _accumulate(windows):
    """slip at theta = 0, 1, 2, ...: the sum of the windows' increments."""
    slip = [np.zeros(I.size)]
    for cells in windows:
        slip.append(slip[-1] + _field(cells))
    return np.arange(len(slip), dtype=float), np.array(slip)


def _band(xi, rows, width=2):
    return [(xi + d, r) for r in rows for d in range(width)]


def test_a_zone_growing_along_its_axis_does_not_move():
    """Rows 0..3+2k at columns 10-11 in window k: no motion, growth 2 rows per unit theta, no birth."""
    theta, slip = _accumulate([_band(10, range(0, 4 + 2 * k)) for k in range(8)])
    s, rows = tracked_zone_measures(theta, slip, I, J, L, H, min_zones=1, early=0.0)
    assert s["motion"] == pytest.approx(0.0, abs=1e-12)
    assert s["growth"] == pytest.approx(2.0 * H)
    assert s["births"] == 0.0 and s["n_zones"] == pytest.approx(1.0)
    # the tilt is increment-weighted, and the depth-mean subtraction weighs the two columns of a
    # row a little differently: a tilt of a few thousandths, against the zones' 0.15-0.75
    assert s["beta"] == pytest.approx(0.0, abs=0.01)


def test_a_zone_moving_across_its_axis_moves_one_column_per_window():
    """Rows 0..9 at columns 10+k, 11+k in window k: motion 1 column per unit theta, no growth;
    the accumulated slip is 2 + 7 columns wide where the zone is 2: Sec. 3's width is 7."""
    K = 8
    theta, slip = _accumulate([_band(10 + k, range(10)) for k in range(K)])
    s, _ = tracked_zone_measures(theta, slip, I, J, L, H, min_zones=1, early=0.0)
    assert s["motion"] == pytest.approx(1.0) and s["growth"] == pytest.approx(0.0, abs=1e-12)
    width, n, own = triangle_width(slip[-1], slip[-1] - slip[-2], I, J, L)
    assert (n, own) == (1, 2.0) and width == pytest.approx(K - 1)


def test_a_zone_born_elsewhere_is_a_birth_not_a_motion():
    """One zone stays at columns 5-6; from window 4 on a second appears at 20-21: one birth in
    the windows after the first, and no motion of either; the pattern's shift would have seen one."""
    windows = [_band(5, range(8)) + (_band(20, range(8)) if k >= 4 else []) for k in range(8)]
    theta, slip = _accumulate(windows)
    s, _ = tracked_zone_measures(theta, slip, I, J, L, H, min_zones=1, early=0.0)
    assert s["motion"] == pytest.approx(0.0, abs=1e-12)
    assert s["births"] == pytest.approx(1 / 7)  # one in the 7 windows after the first


def test_a_zone_keeps_its_identity_across_a_one_column_step_and_each_continues_once():
    a = window_zones(_field(_band(10, range(6))), I, J, L, H)
    b = window_zones(_field(_band(11, range(6)) + _band(30, range(6))), I, J, L, H)
    links = link_zones(a, b)
    assert sorted(links, key=lambda k: (k is None, k)) == [0, None]
