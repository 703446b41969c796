"""Side against side: every measure, its comparison error, each side's measured uncertainty, and
the verdict of ASME V&V 20.

For each asserted measure E is the comparison error (the difference of the two sides' values,
relative where the measure is a size), T its target (a fixed tolerance, the floor), and
``u = sqrt(u_a^2 + u_b^2)`` the validation uncertainty: ``u_a``, ``u_b`` the standard
uncertainties of each side's value, measured from that side's variants (``Side.variants``:
physically equivalent runs, the model's wall stiffness, step and a perturbation, each engine's
rate, damping and start). A side's value is the mean over its runs (the side and its variants),
and a field's or set's E the mean distance over every pair of runs of the two sides
(``side_value``, ``side_distance``); the E of the two reference runs alone is kept beside it
(``Row.diff_ref``). The rule, ``decide``:

* **not determined** if ``u > T`` (the sides themselves do not fix the measure to its target:
  ``2 u`` exceeds twice it), whatever E is; never counted as passing;
* **pass** if ``|E| <= max(T, 2 u)``;
* **fail** otherwise: the sides disagree beyond their combined uncertainty, a finding.

A side without variants has ``u = 0``: its uncertainty is not measured, and the target alone
decides. The paper's claims about each side ("the first slip at the free surface", "slip on eta
contacts", "zones within 25 degrees of eta") are no agreement between sides: they are checked
per side (``claims``) and reported apart.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import measures as M

PASS, FAIL, UNDETERMINED, REPORTED = "pass", "fail", "not determined", "reported"
COVERAGE = 2.0  # k of the expanded uncertainty k u (about 95% for a normal error)

TOL = dict(
    onset_rel=0.01,  # onset theta within 1% (first contact and robust)
    onset_depth=2,  # claim: first slip at the free surface
    jaccard_early=0.97, jaccard_early_until=8.0,
    jaccard_mid=0.90, jaccard_mid_until=14.0,
    eta_share=0.99,  # claim; the agreement row asks the shares to differ by at most 1 - this
    total_slip_rel=0.05, torque_rel=0.01, slip_torque_until=16.0,
    orient_max=25.0,  # claim: zones within this of eta
    orient_from=14.0, orient_mean_diff=10.0, orient_window=2.0,
    field_rel=0.01,  # initial and pre-onset N, T (relative L2)
)


def decide(E, target: float, u: float) -> str:
    """The verdict of one measure (module doc): not determined, pass or fail."""
    if E is None or not np.isfinite(E):
        return FAIL
    if u > target:
        return UNDETERMINED
    return PASS if abs(E) <= max(target, COVERAGE * u) else FAIL


@dataclass
class Row:
    """One measure of one pair: both values, the comparison error ``diff`` (E), the target, each
    side's standard uncertainty and the verdict (``status``). A reported row has no target."""

    measure: str
    a: object
    b: object
    diff: object
    tolerance: str
    status: str
    theta: float | None = None
    target: float | None = None
    u_a: float = 0.0
    u_b: float = 0.0
    diff_ref: object = None  # E of the two reference runs alone (no variants): for the reader
    a_ref: object = None  # the reference runs' values (a and b are the sides', over their runs)
    b_ref: object = None

    @property
    def asserted(self) -> bool:
        return self.status != REPORTED

    @property
    def ok(self) -> bool | None:
        """True for pass, False for fail or not determined, None for a reported row."""
        return None if not self.asserted else self.status == PASS

    @property
    def u(self) -> float:
        return math.hypot(self.u_a or 0.0, self.u_b or 0.0)

    @property
    def bound(self) -> float | None:
        return None if self.target is None else max(self.target, COVERAGE * self.u)

    # the names the rate benchmarks read
    @property
    def score(self):
        return self.diff if isinstance(self.diff, (int, float, np.floating)) else None

    @property
    def width(self):
        return self.bound

    def as_dict(self):
        return dict(measure=self.measure, theta=self.theta, a=self.a, b=self.b, diff=self.diff,
                    tolerance=self.tolerance, status=self.status, ok=self.ok, target=self.target,
                    u_a=self.u_a, u_b=self.u_b, u=self.u, bound=self.bound, diff_ref=self.diff_ref,
                    a_ref=self.a_ref, b_ref=self.b_ref)


@dataclass
class Claim:
    """One of the paper's claims checked on one side."""

    side: str
    claim: str
    value: object
    limit: str
    holds: bool
    theta: float | None = None

    def as_dict(self):
        return dict(side=self.side, claim=self.claim, value=self.value, limit=self.limit, holds=self.holds,
                    theta=self.theta)


def _fmt(x, nd=4):
    if x is None:
        return "-"
    if isinstance(x, (float, np.floating)):
        return f"{x:.{nd}g}"
    return str(x)


# --- each side's uncertainty, from its variants ------------------------------------------------
def runs(side) -> list:
    """The side and its variants (physically equivalent runs of it)."""
    return [side] + list(getattr(side, "variants", []) or [])


def _finite(vals) -> list:
    return [float(v) for v in vals if v is not None and np.isfinite(v)]


def side_value(side, f):
    """A side's value of a scalar measure ``f``: the mean over its runs that have one, or None
    when the side's own run has none (a measure a side never reaches is not averaged into one).

    The reference run is one draw of its side; in a late, chaotic state it may lie at the edge of
    its side's runs (at L = 30, theta 14, YADE's reference run is the farthest of its runs from
    the model), so an E from it alone scatters as much as one run does. The mean over the runs
    has less scatter; u stays the spread of one run (``u_value``), because most variants are
    systematic choices (rate, damping, wall stiffness) that averaging does not remove."""
    ref = f(side)
    if ref is None or not np.isfinite(ref):
        return ref
    return float(np.mean(_finite(f(s) for s in runs(side))))


def side_distance(a, b, dist):
    """E of a field or set measure: the mean of ``dist`` over every pair of a run of ``a`` and a
    run of ``b`` (the same expectation as one pair's distance, less scatter); None when the two
    reference runs have no distance."""
    ref = dist(b, a)
    if ref is None or not np.isfinite(ref):
        return ref
    return float(np.mean(_finite(dist(y, x) for x in runs(a) for y in runs(b))))


def u_value(side, f, relative: bool) -> float:
    """Sample standard deviation of ``f`` over the side's runs (relative to the side's value,
    ``side_value``, for a relative measure); 0 with fewer than two finite values."""
    vals = _finite(f(s) for s in runs(side))
    if len(vals) < 2:
        return 0.0
    sd = float(np.std(vals, ddof=1))
    if relative:
        ref = side_value(side, f)
        return sd / abs(ref) if ref not in (None, 0) and np.isfinite(ref) else 0.0
    return sd


def u_distance(side, dist) -> float:
    """For a field or a set, the RMS distance of each variant to the side, over sqrt(2): the
    standard deviation of one run about the mean if the runs scatter alike."""
    d = _finite(dist(v, side) for v in runs(side)[1:])
    return float(np.sqrt(np.mean(np.square(d)) / 2.0)) if d else 0.0


def _rel(a, b):
    return None if a in (None, 0) or b is None or not (np.isfinite(a) and np.isfinite(b)) else b / a - 1


def _tol_text(target, relative=True, unit=""):
    return f"abs(E) <= max({target:.0%}, 2u)" if relative else f"abs(E) <= max({target:g}{unit}, 2u)"


def value_row(name, a, b, f, target, relative=True, theta=None, unit="", asserted=True) -> Row:
    """A row of a scalar measure ``f(side)``: E = b/a - 1 (relative) or b - a, of the sides'
    values (``side_value``)."""
    def err(x, y):
        return _rel(x, y) if relative else (None if x is None or y is None else y - x)

    va, vb, ra, rb = side_value(a, f), side_value(b, f), f(a), f(b)
    E, E_ref = err(va, vb), err(ra, rb)
    if not asserted:
        return Row(name, va, vb, E, "reported", REPORTED, theta, diff_ref=E_ref, a_ref=ra, b_ref=rb)
    ua, ub = u_value(a, f, relative), u_value(b, f, relative)
    return Row(name, va, vb, E, _tol_text(target, relative, unit), decide(E, target, math.hypot(ua, ub)), theta,
               target, ua, ub, E_ref, ra, rb)


def distance_row(name, a, b, dist, target, theta=None, values=(None, None), asserted=True) -> Row:
    """A row of a field or set measure: E = ``side_distance``, each side's u from its variants;
    ``values`` are the reference runs' (set sizes, say)."""
    E, E_ref = side_distance(a, b, dist), dist(b, a)
    if not asserted:
        return Row(name, values[0], values[1], E, "reported", REPORTED, theta, diff_ref=E_ref, a_ref=values[0],
                   b_ref=values[1])
    ua, ub = u_distance(a, dist), u_distance(b, dist)
    return Row(name, values[0], values[1], E, f"E <= max({target:.3g}, 2u)", decide(E, target, math.hypot(ua, ub)),
               theta, target, ua, ub, E_ref, values[0], values[1])


# --- the measures ------------------------------------------------------------------------------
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
    """Per window ``(theta - width, theta]``: clusters, the zones' weighted mean angle to eta (the
    surface-parallel front left out, ``measures.zone_population``), the front's share, anisotropy."""
    out = {}
    have = set(round(t, 9) for t in side.thetas)
    for th in thetas:
        lo = th - width
        if round(lo, 9) not in have or round(th, 9) not in have:
            continue
        inc = side.at(th)["dPsi"] - side.at(lo)["dPsi"]
        clusters, mean_all = M.zone_orientation(side.ops.lat, side.scene.a0, inc)
        mean, front = M.zone_population(clusters)
        out[th] = dict(clusters=clusters, mean=mean, mean_all=mean_all, front_share=front,
                       anisotropy=M.correlation_anisotropy(side.ops.lat, inc))
    return out


def _window_angle(side, t, w, cache):
    key = (id(side), t)
    if key not in cache:
        cache[key] = orientation_windows(side, [t], w).get(t, {}).get("mean")
    return cache[key]


def onset_rows(a, b, tol):
    """The first contact's onset and the robust onset (a tenth of the first slip's row), each
    within onset_rel."""
    yield value_row("onset theta", a, b, lambda s: s.onset, tol["onset_rel"])
    if getattr(a, "robust_onset", None) is not None and getattr(b, "robust_onset", None) is not None:
        yield value_row("robust onset theta (a tenth of the first slip's row)", a, b, lambda s: s.robust_onset,
                        tol["onset_rel"])


def field_rows(a, b, common, tol):
    """N at theta = 0, and N and T at the last common snapshot before either onset."""
    def field(q, t):
        return lambda x, y: M.relative_l2(x.at(t)[q], y.at(t)[q])
    if 0.0 in common:
        yield distance_row("initial N (rel. L2)", a, b, field("N", 0.0), tol["field_rel"], 0.0)
    pre = [t for t in common if 0 < t < min(a.onset or np.inf, b.onset or np.inf)]
    if pre:
        t = pre[-1]
        for q in ("N", "T"):
            yield distance_row(f"pre-onset {q} at theta={t:g} (rel. L2)", a, b, field(q, t), tol["field_rel"], t)


def slip_rows(a, b, t, tol, exceptions):
    """At one snapshot: slipped-set Jaccard, total slip, eta share, zone depth."""
    lat = a.ops.lat

    def sset(s):
        return M.slipped_set(s.at(t)["dPsi"], s.scene)

    sa, sb = sset(a), sset(b)
    if not (sa.any() or sb.any()):
        return
    if t <= tol["jaccard_early_until"]:
        lim = tol["jaccard_early"]
    elif t <= tol["jaccard_mid_until"]:
        lim = tol["jaccard_mid"]
    else:
        lim = None
    exceptions[t] = M.set_exceptions(lat, sa, sb)
    yield distance_row(f"slipped set Jaccard distance, theta={t:g}", a, b,
                       lambda x, y: 1.0 - M.jaccard(sset(x), sset(y)), 1 - lim if lim else None, t,
                       (int(sa.sum()), int(sb.sum())), asserted=lim is not None)
    chk = t <= tol["slip_torque_until"]
    yield value_row(f"total slip, theta={t:g}", a, b, lambda s: M.total_slip(s.at(t)["dPsi"], s.scene),
                    tol["total_slip_rel"], theta=t, asserted=chk)
    yield value_row(f"eta share of slip, theta={t:g}", a, b, lambda s: M.eta_share(lat, s.at(t)["dPsi"], s.scene),
                    1 - tol["eta_share"], relative=False, theta=t, asserted=chk)
    yield Row(f"zone depth reached, theta={t:g}", M.zone_depth(lat, sa), M.zone_depth(lat, sb), None,
              "reported", REPORTED, t)


def _torque(side, th):
    return np.interp(th, side.history["theta"].to_numpy(), side.history["wall_torque"].to_numpy())


def torque_rows(a, b, tol):
    """The wall torque theta by theta up to slip_torque_until, each theta with its own u; the row
    is the theta whose error is largest in its own bound (and fails if any theta fails)."""
    th = b.history["theta"].to_numpy()
    th = th[(th > 0) & (th <= min(tol["slip_torque_until"], a.history["theta"].max()))]
    if not th.size:
        return

    def rel(ta, tb):
        with np.errstate(divide="ignore", invalid="ignore"):  # a zero model torque is no scale: never a 0/0
            return np.where(ta != 0, tb / np.where(ta != 0, ta, 1.0) - 1, np.where(tb == 0, 0.0, np.inf))

    va, vb = (np.array([_torque(s, th) for s in runs(x)]) for x in (a, b))
    ta, tb = va.mean(axis=0), vb.mean(axis=0)  # each side's value: the mean over its runs (side_value)
    E, E_ref = rel(ta, tb), rel(va[0], vb[0])

    def u_of(v):
        if len(v) < 2:
            return np.zeros(th.shape)
        m = v.mean(axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(m != 0, np.std(v, axis=0, ddof=1) / np.abs(m), 0.0)

    ua, ub = u_of(va), u_of(vb)
    target = tol["torque_rel"]
    status = [decide(float(e), target, float(np.hypot(x, y))) for e, x, y in zip(E, ua, ub)]
    bounds = np.maximum(target, COVERAGE * np.hypot(ua, ub))
    k = int(np.argmax(np.abs(E) / bounds))
    verdict = FAIL if FAIL in status else UNDETERMINED if UNDETERMINED in status else PASS
    if verdict == FAIL:
        k = max((i for i, s in enumerate(status) if s == FAIL), key=lambda i: abs(E[i]) / bounds[i])
    elif verdict == UNDETERMINED:
        k = next(i for i, s in enumerate(status) if s == UNDETERMINED)
    yield Row(f"wall torque, theta<={min(tol['slip_torque_until'], float(th.max())):g} (the worst theta)",
              float(ta[k]), float(tb[k]), float(E[k]), _tol_text(target), verdict, float(th[k]), target,
              float(ua[k]), float(ub[k]), float(E_ref[k]), float(va[0][k]), float(vb[0][k]))


def orientation_rows(a, b, common, tol, details):
    """The zones' angle to eta per window from orient_from on, and its mean over the windows:
    differences between the sides, with the variants' uncertainty."""
    ends = [t for t in common if t >= tol["orient_from"]]
    w = tol["orient_window"]
    oa, ob = orientation_windows(a, ends, w), orientation_windows(b, ends, w)
    details["orientation"] = dict(a=oa, b=ob)
    cache = {(id(a), t): oa[t]["mean"] for t in oa} | {(id(b), t): ob[t]["mean"] for t in ob}
    windows = [t for t in ends if t in oa and t in ob and oa[t]["mean"] is not None and ob[t]["mean"] is not None]
    for t in windows:
        yield value_row(f"zone angle to eta, window ({t - w:g}, {t:g}]", a, b,
                        lambda s, t=t: _window_angle(s, t, w, cache), tol["orient_mean_diff"], relative=False,
                        theta=t, unit=" deg")
        an_a, an_b = oa[t]["anisotropy"], ob[t]["anisotropy"]
        yield Row(f"increment correlation eta/xi/surface, window ending {t:g}",
                  "/".join(f"{an_a[k]:.2f}" for k in ("eta", "xi", "surface")),
                  "/".join(f"{an_b[k]:.2f}" for k in ("eta", "xi", "surface")), None,
                  "reported (eta largest = zones along eta)", REPORTED, t)
        yield Row(f"surface-parallel front's share of the slip increment, window ending {t:g}",
                  oa[t]["front_share"], ob[t]["front_share"], None, "reported", REPORTED, t)
    if windows:
        def mean_angle(s):
            vals = [_window_angle(s, t, w, cache) for t in windows]
            vals = [v for v in vals if v is not None]
            return float(np.mean(vals)) if vals else None
        yield value_row(f"mean zone angle over windows ending {windows[0]:g}-{windows[-1]:g}", a, b, mean_angle,
                        tol["orient_mean_diff"], relative=False, unit=" deg")


def tension_row(a, b, common):
    """Reported: past the first tension the linear model has left its validity."""
    ta = next((float(t) for t in common if (a.at(t)["N"] > 0).any()), None)
    tb = next((float(t) for t in common if (~b.at(t)["present"]).any() or (b.at(t)["N"] > 0).any()), None)
    return Row("first theta with tension (model N>0) / opened contact (DEM)", ta, tb, None, "reported", REPORTED)


def claims(side, tol=TOL) -> list:
    """The paper's claims on one side: the first slip at the free surface, slip on eta contacts,
    the zones along eta (within orient_max from orient_from on)."""
    out = []
    d = first_slip_depth(side)
    out.append(Claim(side.name, "first slip at the free surface (depth L-1-i-j)", d, f"<= {tol['onset_depth']}",
                     d is not None and d <= tol["onset_depth"]))
    lat = side.ops.lat
    for t in side.thetas:
        if 0 < t <= tol["slip_torque_until"] and M.slipped_set(side.at(t)["dPsi"], side.scene).any():
            e = M.eta_share(lat, side.at(t)["dPsi"], side.scene)
            out.append(Claim(side.name, "share of the slip on eta contacts", e, f">= {tol['eta_share']}",
                             e >= tol["eta_share"], t))
    ends = [t for t in side.thetas if t >= tol["orient_from"]]
    for t, o in orientation_windows(side, ends, tol["orient_window"]).items():
        if o["mean"] is not None:
            out.append(Claim(side.name, "zones along eta: their angle to eta (deg)", o["mean"],
                             f"< {tol['orient_max']:g}", o["mean"] < tol["orient_max"], t))
    return out


def compare_sides(a, b, tol=TOL):
    """Rows of the comparison of side ``a`` (reference, usually the model) with side ``b``, each
    with its verdict; ``a.variants`` and ``b.variants`` give the uncertainty."""
    common = common_thetas(a, b)
    details = dict(exceptions={}, orientation={})
    rows = list(onset_rows(a, b, tol)) + list(field_rows(a, b, common, tol))
    for t in common:
        rows += slip_rows(a, b, t, tol, details["exceptions"])
    rows += torque_rows(a, b, tol)
    rows += orientation_rows(a, b, common, tol, details)
    rows.append(tension_row(a, b, common))
    return rows, details


def verdict(rows) -> dict:
    """Counts of a pair's asserted rows: passed, failed, not determined, asserted."""
    asserted = [r for r in rows if r.asserted]
    return dict(passed=sum(r.status == PASS for r in asserted), failed=sum(r.status == FAIL for r in asserted),
                undetermined=sum(r.status == UNDETERMINED for r in asserted), asserted=len(asserted))
