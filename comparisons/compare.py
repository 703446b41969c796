"""Side against side: every measure, its tolerance, pass or fail (issue 4's targets).

The tolerances come from trial runs of YADE against an independent implementation of the
model on the default scene (L = 30, paper parameters); they are targets, not knobs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import measures as M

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
    measure: str
    a: object
    b: object
    diff: object
    tolerance: str
    ok: bool | None  # None: reported, not asserted

    def as_dict(self):
        return dict(measure=self.measure, a=self.a, b=self.b, diff=self.diff, tolerance=self.tolerance, ok=self.ok)


def _fmt(x, nd=4):
    if x is None:
        return "-"
    if isinstance(x, (float, np.floating)):
        return f"{x:.{nd}g}"
    return str(x)


def first_slip_depth(side) -> int | None:
    """Depth below the free surface of the most-slipped contact at the first snapshot where
    anything slipped (the same rule on both sides)."""
    for th in side.thetas:
        f = side.at(th)
        mask = M.slipped_set(f["dPsi"], side.scene)
        if mask.any():
            c = int(np.argmax(np.abs(f["dPsi"])))
            return int(side.ops.lat.depth()[c])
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


def _interp(h, th):
    return np.interp(th, h["theta"].to_numpy(), h["wall_torque"].to_numpy())


def compare_sides(a, b, tol=TOL):
    """Rows of the comparison of side ``a`` (reference, usually the model) with side ``b``."""
    rows: list[Row] = []
    lat = a.ops.lat
    common = sorted(set(round(t, 9) for t in a.thetas) & set(round(t, 9) for t in b.thetas))
    # onset
    if a.onset is not None and b.onset is not None and np.isfinite(a.onset) and np.isfinite(b.onset):
        rel = b.onset / a.onset - 1
        rows.append(Row("onset theta", a.onset, b.onset, rel, f"|rel| <= {tol['onset_rel']:.0%}",
                        abs(rel) <= tol["onset_rel"]))
    else:
        rows.append(Row("onset theta", a.onset, b.onset, None, "both finite", False))
    da, db = first_slip_depth(a), first_slip_depth(b)
    rows.append(Row("depth of first slip (L-1-i-j)", da, db, None, f"<= {tol['onset_depth']} in both",
                    da is not None and db is not None and da <= tol["onset_depth"] and db <= tol["onset_depth"]))
    # initial and pre-onset fields
    if 0.0 in common:
        fa, fb = a.at(0.0), b.at(0.0)
        e = M.relative_l2(fb["N"], fa["N"])
        rows.append(Row("initial N (rel. L2)", None, None, e, f"<= {tol['field_rel']:.0%}", e <= tol["field_rel"]))
    pre = [t for t in common if 0 < t < min(a.onset or np.inf, b.onset or np.inf)]
    if pre:
        t = pre[-1]
        fa, fb = a.at(t), b.at(t)
        eN, eT = M.relative_l2(fb["N"], fa["N"]), M.relative_l2(fb["T"], fa["T"])
        rows.append(Row(f"pre-onset N at theta={t:g} (rel. L2)", None, None, eN, f"<= {tol['field_rel']:.0%}",
                        eN <= tol["field_rel"]))
        rows.append(Row(f"pre-onset T at theta={t:g} (rel. L2)", None, None, eT, f"<= {tol['field_rel']:.0%}",
                        eT <= tol["field_rel"]))
    # slipped sets, total slip, eta share, depth
    details = dict(exceptions={}, orientation={})
    for t in common:
        fa, fb = a.at(t), b.at(t)
        sa, sb = M.slipped_set(fa["dPsi"], a.scene), M.slipped_set(fb["dPsi"], b.scene)
        if not (sa.any() or sb.any()):
            continue
        J = M.jaccard(sa, sb)
        if t <= tol["jaccard_early_until"]:
            lim, ok = tol["jaccard_early"], J >= tol["jaccard_early"]
        elif t <= tol["jaccard_mid_until"]:
            lim, ok = tol["jaccard_mid"], J >= tol["jaccard_mid"]
        else:
            lim, ok = None, None
        ex = M.set_exceptions(lat, sa, sb)
        details["exceptions"][t] = ex
        rows.append(Row(f"slipped set Jaccard, theta={t:g}", int(sa.sum()), int(sb.sum()), J,
                        f">= {lim}" if lim else "reported", ok))
        ta, tb = M.total_slip(fa["dPsi"]), M.total_slip(fb["dPsi"])
        rel = tb / ta - 1 if ta > 0 else None
        chk = t <= tol["slip_torque_until"]
        rows.append(Row(f"total slip, theta={t:g}", ta, tb, rel,
                        f"|rel| <= {tol['total_slip_rel']:.0%}" if chk else "reported",
                        (rel is not None and abs(rel) <= tol["total_slip_rel"]) if chk else None))
        ea, eb = M.eta_share(lat, fa["dPsi"]), M.eta_share(lat, fb["dPsi"])
        rows.append(Row(f"eta share of slip, theta={t:g}", ea, eb, None, f">= {tol['eta_share']} in both",
                        ea >= tol["eta_share"] and eb >= tol["eta_share"]))
        rows.append(Row(f"zone depth reached, theta={t:g}", M.zone_depth(lat, sa), M.zone_depth(lat, sb),
                        None, "reported", None))
    # wall torque against theta
    hb = b.history
    th = hb["theta"].to_numpy()
    th = th[(th > 0) & (th <= min(tol["slip_torque_until"], a.history["theta"].max()))]
    if th.size:
        ta, tb = _interp(a.history, th), _interp(hb, th)
        rel = np.abs(tb / ta - 1)
        k = int(np.argmax(rel))
        rows.append(Row(f"wall torque, max rel. diff theta<={tol['slip_torque_until']:g}", float(ta[k]), float(tb[k]),
                        float(rel[k]), f"<= {tol['torque_rel']:.0%}", float(rel[k]) <= tol["torque_rel"]))
    # orientation
    ends = [t for t in common if t >= tol["orient_from"]]
    oa = orientation_windows(a, ends, tol["orient_window"])
    ob = orientation_windows(b, ends, tol["orient_window"])
    details["orientation"] = dict(a=oa, b=ob)
    ma, mb = [], []
    for t in ends:
        if t not in oa or t not in ob:
            continue
        xa, xb = oa[t]["mean"], ob[t]["mean"]
        ok = xa is not None and xb is not None and xa < tol["orient_max"] and xb < tol["orient_max"]
        rows.append(Row(f"zone angle to eta, window ({t - tol['orient_window']:g}, {t:g}]", xa, xb,
                        None if (xa is None or xb is None) else xb - xa, f"< {tol['orient_max']:g} deg in both", ok))
        if xa is not None:
            ma.append(xa)
        if xb is not None:
            mb.append(xb)
        an_a, an_b = oa[t]["anisotropy"], ob[t]["anisotropy"]
        rows.append(Row(f"increment correlation eta/xi/surface, window ending {t:g}",
                        "/".join(f"{an_a[k]:.2f}" for k in ("eta", "xi", "surface")),
                        "/".join(f"{an_b[k]:.2f}" for k in ("eta", "xi", "surface")), None,
                        "reported (eta largest = zones along eta)", None))
    if ma and mb:
        d = float(np.mean(mb) - np.mean(ma))
        rows.append(Row(f"mean zone angle over windows ending {tol['orient_from']:g}-{ends[-1]:g}", float(np.mean(ma)),
                        float(np.mean(mb)), d, f"|diff| <= {tol['orient_mean_diff']:g} deg",
                        abs(d) <= tol["orient_mean_diff"]))
    # tension (reported: past it the linear model has left its validity)
    ta_ = next((float(t) for t in common if (a.at(t)["N"] > 0).any()), None)
    tb_ = next((float(t) for t in common if (~b.at(t)["present"]).any() or (b.at(t)["N"] > 0).any()), None)
    rows.append(Row("first theta with tension (model N>0) / opened contact (DEM)", ta_, tb_, None, "reported", None))
    return rows, details


def verdict(rows) -> tuple[int, int]:
    asserted = [r for r in rows if r.ok is not None]
    return sum(1 for r in asserted if r.ok), len(asserted)


def rows_to_markdown(rows, a_name, b_name) -> str:
    out = [f"| measure | {a_name} | {b_name} | difference | tolerance | result |", "|---|---|---|---|---|---|"]
    for r in rows:
        res = "-" if r.ok is None else ("pass" if r.ok else "**FAIL**")
        diff = _fmt(r.diff)
        out.append(f"| {r.measure} | {_fmt(r.a)} | {_fmt(r.b)} | {diff} | {r.tolerance} | {res} |")
    return "\n".join(out)
