"""Side against side: every measure, its tolerance, pass or fail.

The tolerances come from trial runs of YADE against an independent implementation of the
model on the default scene (L = 30, paper parameters); they are targets, not knobs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import measures as M

# a late, chaotic measure is asserted against max(tolerance, this many ensemble standard deviations)
ENSEMBLE_SIGMAS = 2.0

TOL = dict(
    onset_rel=0.01,  # onset theta within 1%
    onset_depth=2,  # first slip at the free surface
    jaccard_early=0.97, jaccard_early_until=8.0,
    jaccard_mid=0.90, jaccard_mid_until=14.0,
    eta_share=0.99,
    total_slip_rel=0.05, torque_rel=0.01, slip_torque_until=16.0,
    orient_max=25.0, orient_from=14.0, orient_mean_diff=10.0, orient_window=2.0,
    field_rel=0.01,  # initial and pre-onset N, T (relative L2)
)


@dataclass
class Row:
    """One measure of one pair. ``score`` is the number the tolerance is applied to and
    ``width`` the tolerance's size on that number (how far the score may move before the row
    could change its verdict): they make rows of different pairs comparable (rate benchmarks,
    ensembles)."""

    measure: str
    a: object
    b: object
    diff: object
    tolerance: str
    ok: bool | None  # None: reported, not asserted
    theta: float | None = None
    score: float | None = None
    width: float | None = None
    spread: float | None = None  # the model's round-off ensemble std of the score, when one was given
    widened: bool = False  # the tolerance was max(target, ENSEMBLE_SIGMAS x spread) and the spread won

    def as_dict(self):
        return dict(measure=self.measure, theta=self.theta, a=self.a, b=self.b, diff=self.diff,
                    tolerance=self.tolerance, ok=self.ok, score=self.score, width=self.width,
                    spread=self.spread, widened=self.widened)


def _fmt(x, nd=4):
    if x is None:
        return "-"
    if isinstance(x, (float, np.floating)):
        return f"{x:.{nd}g}"
    return str(x)


def _rel_tol(t):
    return f"abs(rel) <= {t:.0%}"


def widen(target: float, spread: float | None):
    """``(bound, spread, widened)``: the target, or ``ENSEMBLE_SIGMAS`` ensemble standard
    deviations where the model's own round-off spread is larger (a chaotic late measure)."""
    if spread is None or not np.isfinite(spread):
        return target, None, False
    w = ENSEMBLE_SIGMAS * spread
    return (w, spread, True) if w > target else (target, spread, False)


def _widened_text(target_text: str, bound: float, spread, widened: bool, pct=True) -> str:
    if spread is None:
        return target_text
    fmt = (lambda x: f"{x:.2%}") if pct else (lambda x: f"{x:.3g}")
    if widened:
        return f"{target_text.split('<=')[0]}<= {fmt(bound)} ({ENSEMBLE_SIGMAS:g} ensemble std; target {target_text.split('<=')[1].strip()})"
    return f"{target_text} (ensemble std {fmt(spread)})"


def common_thetas(a, b):
    return sorted(set(round(t, 9) for t in a.thetas) & set(round(t, 9) for t in b.thetas))


def first_slip_depth(side) -> int | None:
    """Depth below the free surface of the most-slipped contact at the first snapshot where
    anything slipped (the same rule on both sides)."""
    for th in side.thetas:
        f = side.at(th)
        if M.slipped_set(f["dPsi"], side.scene).any():
            # a contact a DEM lost has no slip (NaN): never the most slipped, whatever argmax does with NaN
            d = np.abs(np.asarray(f["dPsi"], float))
            return int(side.ops.lat.depth()[int(np.argmax(np.where(np.isfinite(d), d, -np.inf)))])
    return None


def orientation_windows(side, thetas, width):
    """Per window ``(theta - width, theta]``: clusters, weighted mean angle to eta, anisotropy."""
    out = {}
    have = set(round(t, 9) for t in side.thetas)
    for th in thetas:
        lo = th - width
        if round(lo, 9) not in have or round(th, 9) not in have:
            continue
        inc = side.at(th)["dPsi"] - side.at(lo)["dPsi"]
        clusters, mean = M.zone_orientation(side.ops.lat, side.scene.a0, inc)
        out[th] = dict(clusters=clusters, mean=mean, anisotropy=M.correlation_anisotropy(side.ops.lat, inc))
    return out


def onset_rows(a, b, tol):
    """Onset of slip within ``onset_rel``; the first slip at the free surface on both sides."""
    if a.onset is not None and b.onset is not None and np.isfinite(a.onset) and np.isfinite(b.onset):
        rel = b.onset / a.onset - 1
        yield Row("onset theta", a.onset, b.onset, rel, _rel_tol(tol["onset_rel"]), abs(rel) <= tol["onset_rel"],
                  score=rel, width=tol["onset_rel"])
    else:
        yield Row("onset theta", a.onset, b.onset, None, "both finite", False)
    da, db = first_slip_depth(a), first_slip_depth(b)
    yield Row("depth of first slip (L-1-i-j)", da, db, None, f"<= {tol['onset_depth']} in both",
              da is not None and db is not None and da <= tol["onset_depth"] and db <= tol["onset_depth"],
              score=None if db is None else float(db), width=float(tol["onset_depth"]))


def field_rows(a, b, common, tol):
    """N at theta = 0, and N and T at the last common snapshot before either onset."""
    lim = f"<= {tol['field_rel']:.0%}"
    if 0.0 in common:
        e = M.relative_l2(b.at(0.0)["N"], a.at(0.0)["N"])
        yield Row("initial N (rel. L2)", None, None, e, lim, e <= tol["field_rel"], 0.0, e, tol["field_rel"])
    pre = [t for t in common if 0 < t < min(a.onset or np.inf, b.onset or np.inf)]
    if pre:
        t = pre[-1]
        fa, fb = a.at(t), b.at(t)
        for q in ("N", "T"):
            e = M.relative_l2(fb[q], fa[q])
            yield Row(f"pre-onset {q} at theta={t:g} (rel. L2)", None, None, e, lim, e <= tol["field_rel"], t, e,
                      tol["field_rel"])


def slip_rows(a, b, t, tol, exceptions, spread=None):
    """At one snapshot: slipped-set Jaccard, total slip, eta share, zone depth."""
    lat = a.ops.lat
    fa, fb = a.at(t), b.at(t)
    sa, sb = M.slipped_set(fa["dPsi"], a.scene), M.slipped_set(fb["dPsi"], b.scene)
    if not (sa.any() or sb.any()):
        return
    J = M.jaccard(sa, sb)
    if t <= tol["jaccard_early_until"]:
        lim = tol["jaccard_early"]
    elif t <= tol["jaccard_mid_until"]:
        lim = tol["jaccard_mid"]
    else:
        lim = None
    exceptions[t] = M.set_exceptions(lat, sa, sb)
    yield Row(f"slipped set Jaccard, theta={t:g}", int(sa.sum()), int(sb.sum()), J,
              f">= {lim}" if lim else "reported", (J >= lim) if lim else None, t, J, (1 - lim) if lim else None)
    ta, tb = M.total_slip(fa["dPsi"], a.scene), M.total_slip(fb["dPsi"], b.scene)
    rel = tb / ta - 1 if ta > 0 else None
    chk = t <= tol["slip_torque_until"]
    bound, sd, wide = widen(tol["total_slip_rel"], None if spread is None else spread.total_slip.get(float(t)))
    text = _widened_text(_rel_tol(tol["total_slip_rel"]), bound, sd, wide) if chk else "reported"
    yield Row(f"total slip, theta={t:g}", ta, tb, rel, text,
              (rel is not None and abs(rel) <= bound) if chk else None, t, rel, bound, sd, wide and chk)
    ea, eb = M.eta_share(lat, fa["dPsi"], a.scene), M.eta_share(lat, fb["dPsi"], b.scene)
    yield Row(f"eta share of slip, theta={t:g}", ea, eb, None, f">= {tol['eta_share']} in both",
              ea >= tol["eta_share"] and eb >= tol["eta_share"], t, eb, 1 - tol["eta_share"])
    yield Row(f"zone depth reached, theta={t:g}", M.zone_depth(lat, sa), M.zone_depth(lat, sb), None,
              "reported", None, t)


def torque_rows(a, b, tol, spread=None):
    """The wall torque against theta: the largest relative difference up to slip_torque_until
    (with an ensemble spread: the largest difference measured in its own bound, theta by theta)."""
    th = b.history["theta"].to_numpy()
    th = th[(th > 0) & (th <= min(tol["slip_torque_until"], a.history["theta"].max()))]
    if not th.size:
        return
    ta = np.interp(th, a.history["theta"].to_numpy(), a.history["wall_torque"].to_numpy())
    tb = np.interp(th, b.history["theta"].to_numpy(), b.history["wall_torque"].to_numpy())
    # a zero model torque is no scale: infinitely off unless the other is zero too (never a 0/0 NaN)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(ta != 0, np.abs(tb / np.where(ta != 0, ta, 1.0) - 1), np.where(tb == 0, 0.0, np.inf))
    sd = spread.torque_at(th) if spread is not None else None
    bounds = np.full(th.shape, tol["torque_rel"]) if sd is None else np.maximum(tol["torque_rel"], ENSEMBLE_SIGMAS * sd)
    k = int(np.argmax(rel / bounds))
    bound, s_k, wide = widen(tol["torque_rel"], None if sd is None else float(sd[k]))
    text = _widened_text(f"<= {tol['torque_rel']:.0%}", bound, s_k, wide)
    yield Row(f"wall torque, max rel. diff theta<={min(tol['slip_torque_until'], float(th.max())):g}",
              float(ta[k]), float(tb[k]),
              float(rel[k]), text, float(rel[k]) <= bound, float(th[k]), float(rel[k]), bound, s_k, wide)


def orientation_rows(a, b, common, tol, details, spread=None):
    """Zone angle to eta per window from orient_from on, and the mean over the windows."""
    ends = [t for t in common if t >= tol["orient_from"]]
    w = tol["orient_window"]
    oa, ob = orientation_windows(a, ends, w), orientation_windows(b, ends, w)
    details["orientation"] = dict(a=oa, b=ob)
    ma, mb = [], []
    for t in ends:
        if t not in oa or t not in ob:
            continue
        xa, xb = oa[t]["mean"], ob[t]["mean"]
        ok = xa is not None and xb is not None and xa < tol["orient_max"] and xb < tol["orient_max"]
        yield Row(f"zone angle to eta, window ({t - w:g}, {t:g}]", xa, xb,
                  None if (xa is None or xb is None) else xb - xa, f"< {tol['orient_max']:g} deg in both", ok, t,
                  xb, tol["orient_max"])
        ma += [xa] if xa is not None else []
        mb += [xb] if xb is not None else []
        an_a, an_b = oa[t]["anisotropy"], ob[t]["anisotropy"]
        yield Row(f"increment correlation eta/xi/surface, window ending {t:g}",
                  "/".join(f"{an_a[k]:.2f}" for k in ("eta", "xi", "surface")),
                  "/".join(f"{an_b[k]:.2f}" for k in ("eta", "xi", "surface")), None,
                  "reported (eta largest = zones along eta)", None, t)
    if ma and mb:
        d = float(np.mean(mb) - np.mean(ma))
        bound, sd, wide = widen(tol["orient_mean_diff"], None if spread is None else spread.zone_angle_mean)
        text = _widened_text(f"abs(diff) <= {tol['orient_mean_diff']:g}", bound, sd, wide, pct=False) + " deg"
        yield Row(f"mean zone angle over windows ending {tol['orient_from']:g}-{ends[-1]:g}", float(np.mean(ma)),
                  float(np.mean(mb)), d, text, abs(d) <= bound, score=d, width=bound, spread=sd, widened=wide)


def tension_row(a, b, common):
    """Reported: past the first tension the linear model has left its validity."""
    ta = next((float(t) for t in common if (a.at(t)["N"] > 0).any()), None)
    tb = next((float(t) for t in common if (~b.at(t)["present"]).any() or (b.at(t)["N"] > 0).any()), None)
    return Row("first theta with tension (model N>0) / opened contact (DEM)", ta, tb, None, "reported", None)


def compare_sides(a, b, tol=TOL, spread=None):
    """Rows of the comparison of side ``a`` (reference, usually the model) with side ``b``.

    ``spread``: an ``ensemble.Spread`` of the model on this scene; the late, chaotic measures
    (total slip, wall torque, mean zone angle) are then asserted against
    ``max(tolerance, 2 ensemble std)``, every other row keeps its tolerance."""
    common = common_thetas(a, b)
    details = dict(exceptions={}, orientation={})
    rows = list(onset_rows(a, b, tol)) + list(field_rows(a, b, common, tol))
    for t in common:
        rows += slip_rows(a, b, t, tol, details["exceptions"], spread)
    rows += torque_rows(a, b, tol, spread)
    rows += orientation_rows(a, b, common, tol, details, spread)
    rows.append(tension_row(a, b, common))
    return rows, details


def verdict(rows) -> tuple[int, int]:
    asserted = [r for r in rows if r.ok is not None]
    return sum(1 for r in asserted if r.ok), len(asserted)
