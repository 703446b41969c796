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


# --- zones followed from window to window ---------------------------------------------------------
# The pattern shift above counts a zone born at a new place as motion. Following each zone keeps
# three things apart: its motion across its axis (along xi, row by row, on the rows it had
# before), its growth along its axis (its eta' extent), and the birth of new zones.

def _rows_xi(idx, i, j):
    """``{row j: mean xi}`` of one cluster's contacts (unweighted: the depth-mean subtraction
    weighs the contacts of one row differently, which would move a zone that did not move)."""
    return {int(jj): float(i[idx[j[idx] == jj]].mean()) for jj in np.unique(j[idx])}


def window_zones(inc, i, j, L, h, frac=0.2, min_size=4, min_rows=3):
    """The zones of one increment field: per cluster spanning ``min_rows`` rows or more, its
    contacts, weight, tilt ``beta``, eta' extent and mean xi per row."""
    zones = []
    for idx in active_clusters(inc, i, j, L, frac, min_size):
        if np.ptp(j[idx]) + 1 < min_rows:
            continue
        zones.append(dict(idx=set(idx.tolist()), weight=float(inc[idx].sum()), beta=cluster_slope(idx, inc, i, j, h),
                          ell=float(h * (np.ptp(j[idx]) + 1)), rows=_rows_xi(idx, i, j)))
    return zones


def link_zones(prev, cur, reach=2):
    """For each zone of ``cur``, the index of the zone of ``prev`` it continues, or None (a birth).
    A zone continues the earlier one with which it shares the most contacts, or failing that the
    one whose rows it meets within ``reach`` columns; each earlier zone continues at most once."""
    taken, out = set(), []
    for z in cur:
        best, score = None, 0.0
        for k, p in enumerate(prev):
            if k in taken:
                continue
            shared = len(z["idx"] & p["idx"])
            common = set(z["rows"]) & set(p["rows"])
            near = sum(1 for r in common if abs(z["rows"][r] - p["rows"][r]) <= reach)
            s = shared + 0.5 * near  # shared contacts first; a shift of a column or two keeps the identity
            if s > score:
                best, score = k, s
        if best is not None:
            taken.add(best)
        out.append(best)
    return out


def zone_motion(p, z):
    """Motion of a zone across its axis between two windows: the mean shift of its xi on the rows
    present in both (growth along the axis adds rows and moves nothing); NaN without common rows."""
    common = sorted(set(p["rows"]) & set(z["rows"]))
    if not common:
        return np.nan
    return float(np.mean([z["rows"][r] - p["rows"][r] for r in common]))


def tracked_zone_measures(theta, slip, i, j, L, h, theta_stop=None, window=1.0, frac=0.2, min_size=4,
                          min_zones=3, early=3.0):
    """Zones followed from window to window, up to ``theta_stop`` (the first tension, past which
    the linear model no longer holds). Windows of ``window`` in theta, one after the other, each
    its increment's excess over the depth mean (as ``zone_measures``).

    Returns (summary, per-zone-step rows). Summary, over the windows from ``early`` after the zones
    appear to the end: ``motion`` (columns per unit theta, increment-weighted mean over linked
    zones: across-axis motion of a zone), ``growth`` (d ell / d theta of linked zones),
    ``births`` (new zones per unit theta), ``motion_per_growth`` (motion over growth: the slope
    in the units of ``beta``), ``beta`` (increment-weighted tilt), ``n_zones`` (mean per window)."""
    theta = np.asarray(theta, float)
    stop = theta[-1] if theta_stop is None else min(float(theta_stop), theta[-1])
    dt = float(np.median(np.diff(theta)))
    kw = max(1, int(round(window / dt)))
    ends = [t for t in range(kw, theta.size, kw) if theta[t] <= stop + 1e-9]
    windows = []
    for t in ends:
        inc = excess_over_depth_mean(np.maximum(slip[t] - slip[t - kw], 0.0), i, j, L)
        windows.append((float(theta[t]), window_zones(inc, i, j, L, h, frac, min_size)))
    counts = np.array([len(zs) for _, zs in windows])
    appear = windows[int(np.argmax(counts >= min_zones))][0] if (counts >= min_zones).any() else np.inf
    rows, births = [], []
    for (t0, prev), (t1, cur) in zip(windows, windows[1:]):
        links = link_zones(prev, cur)
        births.append((t1, sum(1 for k in links if k is None)))
        for z, k in zip(cur, links):
            if k is None:
                continue
            p = prev[k]
            rows.append(dict(theta=t1, weight=z["weight"], motion=zone_motion(p, z) / (t1 - t0),
                             growth=(z["ell"] - p["ell"]) / (t1 - t0), beta=z["beta"], ell=z["ell"]))
    late = [r for r in rows if r["theta"] >= appear + early]

    def wmean(key):
        v = np.array([r[key] for r in late], float)
        w = np.array([r["weight"] for r in late], float)
        ok = np.isfinite(v) & (w > 0)
        return float(np.average(v[ok], weights=w[ok])) if ok.any() else np.nan

    late_births = [n for t, n in births if t >= appear + early]
    span = window * len(late_births)
    motion, growth = wmean("motion"), wmean("growth")
    summary = dict(theta_zones=appear, theta_stop=stop, motion=motion, growth=growth,
                   births=float(sum(late_births) / span) if span else np.nan,
                   motion_per_growth=motion / growth if growth else np.nan, beta=wmean("beta"),
                   n_zones=float(np.mean([len(zs) for t, zs in windows if t >= appear + early]))
                   if any(t >= appear + early for t, _ in windows) else np.nan)
    return summary, rows


def _row_widths(idx, j):
    return np.array([np.count_nonzero(j[idx] == r) for r in np.unique(j[idx])], float)


def triangle_width(slip_end, inc_last, i, j, L, frac=0.2, min_size=4, min_rows=3, q=90):
    """Sec. 3's migration distance as the paper reads it off Fig. 4: the width of the triangular
    regions of accumulated slip. A zone that stayed put leaves a band as wide as itself; one that
    moved leaves, behind it, a region wider by the distance it moved (a triangle where it moved
    while it grew). So per cluster of the accumulated slip's excess over its depth mean (``frac``
    of the largest, as the zones): the ``q`` percentile of its widths along xi, row by row, minus
    the zones' own width (the median row width of the clusters of ``inc_last``, the last window's
    increments). Returns (slip-weighted mean over the clusters in columns, number of clusters,
    the zones' own width)."""
    own = [_row_widths(idx, j) for idx in active_clusters(excess_over_depth_mean(np.maximum(inc_last, 0.0), i, j, L),
                                                         i, j, L, frac, min_size)]
    own = float(np.median(np.concatenate(own))) if own else np.nan
    ex = excess_over_depth_mean(np.maximum(slip_end, 0.0), i, j, L)
    widths, weights = [], []
    for idx in active_clusters(ex, i, j, L, frac, min_size):
        if np.unique(j[idx]).size < min_rows:
            continue
        widths.append(float(np.percentile(_row_widths(idx, j), q)) - own)
        weights.append(float(ex[idx].sum()))
    if not widths or not np.isfinite(own):
        return np.nan, len(widths), own
    return float(np.average(widths, weights=weights)), len(widths), own
