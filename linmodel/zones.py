"""Measures of growing shear zones in a sequence of eta-slip fields (paper, Secs. 3 and 4).

The paper's two statements about migration measure different things. Sec. 3 reads the width
of the triangular regions of accumulated slip at theta = 20 (a migration *distance*); Sec. 4
infers it from the direction in which a zone grows from its tip (a *tilt*, ``beta = d xi / d
eta'`` in the reduced variables of eq. (21)). A zone can be tilted without moving, and the whole
pattern can drift early on while no zone is tilted. So three measures, kept apart:

Before any of them, each increment field loses its mean at each depth below the free surface
(the uniform slip layer that grows from the surface down, parallel to the surface): what is
left, clipped at zero, is the heterogeneous part, the zones.

* tilt ``beta``: the slope of each growing zone's axis, from the slip *increments* over a window
  of theta (a zone is an 8-connected cluster of eta contacts whose increment is at least ``frac``
  of the window's largest, with ``min_size`` contacts or more), by increment-weighted regression
  of ``xi = i`` on ``eta' = h' j``; the windows' cluster slopes are averaged with the increment as
  weight. Positive: the zone leans toward +xi going up.
* drift ``v_m``: the shift along xi of the whole increment pattern between two windows a lag
  apart (cross-correlation summed over rows, sub-column peak by a parabola), per unit theta.
  Its early part (the first ``early`` in theta after zones appear, i.e. after the first window
  with ``min_zones`` clusters or more) is the early drift of the pattern, the rest the migration
  of grown zones.
* zone length ``ell``: the increment-weighted mean eta'-extent of the clusters; its growth rate
  ``d ell / d theta`` turns the drift into a migration per unit zone length, ``v_m / (d ell/d theta)``,
  a slope in the same units as ``beta``.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage


def _image(values, i, j, L):
    img = np.zeros((L, L))
    img[i, j] = values
    return img


def active_clusters(inc, i, j, L, frac=0.2, min_size=4):
    """Index arrays (into ``inc``) of the 8-connected clusters of contacts with ``inc >= frac max``."""
    if inc.size == 0 or inc.max() <= 0:
        return []
    on = inc >= frac * inc.max()
    lab, n = ndimage.label(_image(on, i, j, L) > 0, structure=np.ones((3, 3)))
    lab_c = lab[i, j]
    out = []
    for k in range(1, n + 1):
        idx = np.nonzero((lab_c == k) & on)[0]
        if idx.size >= min_size:
            out.append(idx)
    return out


def cluster_slope(idx, inc, i, j, h):
    """Increment-weighted regression slope ``d xi / d eta'`` of one cluster (None if it spans one row)."""
    w = inc[idx]
    x, y = i[idx].astype(float), h * j[idx].astype(float)
    ym = np.average(y, weights=w)
    vy = np.average((y - ym) ** 2, weights=w)
    if vy <= 0:
        return None
    return float(np.average((x - np.average(x, weights=w)) * (y - ym), weights=w) / vy)


def window_tilt(inc, i, j, L, h, frac=0.2, min_size=4, min_rows=3):
    """(weighted mean beta, total weight, weighted mean zone length in eta', number of zones)
    over the clusters of one increment field spanning at least ``min_rows`` rows."""
    slopes, weights, lengths = [], [], []
    for idx in active_clusters(inc, i, j, L, frac, min_size):
        if np.ptp(j[idx]) + 1 < min_rows:
            continue
        b = cluster_slope(idx, inc, i, j, h)
        if b is None:
            continue
        slopes.append(b)
        weights.append(inc[idx].sum())
        lengths.append(h * (np.ptp(j[idx]) + 1))
    if not slopes:
        return np.nan, 0.0, np.nan, 0
    w = np.array(weights)
    return float(np.average(slopes, weights=w)), float(w.sum()), float(np.average(lengths, weights=w)), len(slopes)


def pattern_shift(a, b, i, j, L, max_shift=8):
    """Shift ``s`` (columns, sub-column) that best maps pattern ``a`` onto ``b``: ``b(i) ~ a(i - s)``,
    from the cross-correlation summed over rows. NaN when either is empty."""
    A, B = _image(a, i, j, L), _image(b, i, j, L)
    if not (A.sum() > 0 and B.sum() > 0):  # empty, or NaN in a field: no shift to find
        return np.nan
    shifts = np.arange(-max_shift, max_shift + 1)
    c = np.empty(shifts.size)
    for k, s in enumerate(shifts):
        if s >= 0:
            c[k] = (A[: L - s] * B[s:]).sum()
        else:
            c[k] = (A[-s:] * B[: L + s]).sum()
    k = int(np.argmax(c))
    if 0 < k < c.size - 1:
        den = c[k - 1] - 2 * c[k] + c[k + 1]
        off = 0.5 * (c[k - 1] - c[k + 1]) / den if den < 0 else 0.0
    else:
        off = 0.0
    return float(shifts[k] + off)


def excess_over_depth_mean(inc, i, j, L):
    """``inc`` minus its mean over the contacts at the same depth ``L - 1 - i - j``, clipped at 0."""
    depth = L - 1 - i - j
    n = np.bincount(depth, minlength=L)
    m = np.bincount(depth, weights=inc, minlength=L) / np.maximum(n, 1)
    return np.maximum(inc - m[depth], 0.0)


def zone_measures(theta, slip, i, j, L, h, window=1.0, lag=1.0, early=3.0, frac=0.2, min_size=4, min_zones=3):
    """Tilt, drift and zone length of one run.

    theta (n,), slip (n, n_eta): accumulated eta slip at each theta (uniform spacing); i, j the
    lattice indices of the eta contacts; h = h'. Returns a dict of summary numbers and a
    per-window list of rows."""
    theta = np.asarray(theta, float)
    dt = float(np.median(np.diff(theta)))
    kw, kl = max(1, int(round(window / dt))), max(1, int(round(lag / dt)))
    rows = []
    for t in range(kw, theta.size):
        inc = excess_over_depth_mean(np.maximum(slip[t] - slip[t - kw], 0.0), i, j, L)
        beta, wt, ell, nz = window_tilt(inc, i, j, L, h, frac, min_size)
        row = dict(theta=theta[t], beta=beta, weight=wt, ell=ell, n_zones=nz, drift=np.nan)
        if t - kl - kw >= 0:
            prev = excess_over_depth_mean(np.maximum(slip[t - kl] - slip[t - kl - kw], 0.0), i, j, L)
            row["drift"] = pattern_shift(prev, inc, i, j, L) / (kl * dt)
        rows.append(row)
    th = np.array([r["theta"] for r in rows])
    nz = np.array([r["n_zones"] for r in rows])
    appear = float(th[np.argmax(nz >= min_zones)]) if (nz >= min_zones).any() else np.inf
    late = th >= appear + early
    early_m = (th < appear + early) & (th >= appear + lag)

    def wmean(key, m):
        v = np.array([r[key] for r in rows])[m]
        w = np.array([r["weight"] for r in rows])[m]
        ok = np.isfinite(v) & (w > 0)
        return float(np.average(v[ok], weights=w[ok])) if ok.any() else np.nan

    def mean(key, m):
        v = np.array([r[key] for r in rows])[m]
        v = v[np.isfinite(v)]
        return float(v.mean()) if v.size else np.nan

    ell = np.array([r["ell"] for r in rows])
    ok = late & np.isfinite(ell)
    growth = float(np.polyfit(th[ok], ell[ok], 1)[0]) if ok.sum() >= 3 else np.nan
    drift_late = mean("drift", late)
    final = slip[-1]
    out = dict(theta_zones=appear, beta_late=wmean("beta", late), beta_early=wmean("beta", early_m), drift_early=mean("drift", early_m),
               drift_late=drift_late, migration_distance=float(np.nansum([r["drift"] for r in rows if r["theta"] >= appear + early]) * dt),
               ell_growth=growth, migration_per_length=drift_late / growth if growth and np.isfinite(growth) else np.nan,
               n_zones_late=mean("n_zones", late), slipped_fraction_end=float((final > 0).mean()))
    return out, rows
