"""The headline numbers quoted in docs/ and the README are their CSVs' numbers.

Each test reads a committed table with pandas, computes the quoted quantity from it here (not by
calling the code that wrote the page), pulls the number out of the sentence that quotes it, and
asserts that they agree at the precision quoted: within half of the quoted number's last digit
("2.1" covers 2.05-2.15, "8,600" covers 8,599.5-8,600.5, "2.4e8" covers 2.35e8-2.45e8). A changed
CSV or a hand-edited number fails here; rerunning a benchmark means updating the page it feeds.
"""
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import dem_reference

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
NUMBER = r"[+-]?\d[\d,]*(?:\.\d+)?(?:e[+-]?\d+)?"


def _doc(name: str) -> str:
    """The page with its line breaks folded into spaces, so a sentence matches across lines."""
    return " ".join((ROOT / name).read_text().split())


def _csv(name: str) -> pd.DataFrame:
    return pd.read_csv(RESULTS / name, comment="#")


def _one(text: str, pattern: str, doc: str = "") -> re.Match:
    """The single place the pattern matches (a number quoted twice for one fact is an error too)."""
    found = list(re.finditer(pattern, text))
    assert len(found) == 1, f"{doc}: {len(found)} matches for {pattern!r}"
    return found[0]


def _half_last_digit(quoted: str) -> float:
    m = re.fullmatch(r"[+-]?[\d,]*(?:\.(\d+))?(?:e([+-]?\d+))?", quoted)
    assert m, quoted
    return 0.5 * 10.0 ** (int(m.group(2) or 0) - len(m.group(1) or ""))


def _agrees(quoted: str, value: float, what: str):
    """The quoted text is the value rounded as it is written."""
    q = float(quoted.replace(",", ""))
    assert abs(q - value) <= _half_last_digit(quoted) * (1 + 1e-9) + 1e-12, \
        f"{what}: the page says {quoted}, the CSV gives {value:.6g}"


def _check(text: str, pattern: str, values, what: str):
    """Every group of the one match of `pattern` agrees with the value in the same place."""
    m = _one(text, pattern, what)
    assert len(m.groups()) == len(values), (what, m.groups())
    for i, (q, v) in enumerate(zip(m.groups(), values)):
        _agrees(q, v, f"{what} [{i}]")


def _table_rows(name: str, first_cell: str, section: str = "") -> list:
    """Cells of the markdown table rows of `name` whose first cell matches `first_cell`, in the
    section whose heading starts with `section` (the whole page if empty)."""
    text = (ROOT / name).read_text()
    if section:
        parts = re.split(r"^(?=#+ )", text, flags=re.M)
        found = [s for s in parts if re.match(r"#+ " + re.escape(section), s)]
        assert len(found) == 1, (name, section)
        text = found[0]
    rows = []
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and re.fullmatch(first_cell, cells[0]):
            rows.append(cells)
    return rows


def test_the_helpers_fail_on_a_wrong_number():
    _agrees("2.1", 0.021010 * 100, "ok")
    _agrees("8,600", 8599.94, "ok")
    _agrees("2.4e8", 2.41078e8, "ok")
    for quoted, value in [("2.1", 2.16), ("3.0", 2.1), ("8,600", 8598.9), ("2.4e8", 2.3e8), ("16.6", 16.5)]:
        with pytest.raises(AssertionError):
            _agrees(quoted, value, "must fail")


# ---- the contradictions of issue 27, item 5 ------------------------------------------------------

def test_surface_effect_is_eps_to_the_half_as_measured_not_o_eps():
    """docs/reduced_model.md: the onset's deviation from -N'^0 (bench_reduced_onset.csv)."""
    text = _doc("docs/reduced_model.md")
    d = _csv("bench_reduced_onset.csv")
    slopes = {}
    for depth in (2, 8):
        g = d[d.depth == depth].sort_values("kt", ascending=False)
        slopes[depth] = np.polyfit(np.log(g.eps), np.log(1 - g.ratio_median), 1)[0]
    g2 = d[d.depth == 2].sort_values("kt", ascending=False)
    _check(text, rf"the deviation `1 - ratio` at depth 2 goes ({NUMBER}), ({NUMBER}), ({NUMBER}), ({NUMBER}), "
           rf"a least-squares exponent of \*\*({NUMBER})\*\* in eps \(({NUMBER}) at depth 8\)",
           [*(1 - g2.ratio_median), slopes[2], slopes[8]], "onset deviation")
    gap = g2.ratio_median - g2.reduced_ratio_median
    _check(text, rf"gap ({NUMBER}), ({NUMBER}), ({NUMBER}), ({NUMBER}) at depth 2: exponent ({NUMBER})\)",
           [*gap, np.polyfit(np.log(g2.eps), np.log(gap), 1)[0]], "reduced-full gap")
    # the order of the effect, said twice on the page, is the measured one
    assert abs(slopes[2] - 0.5) < 0.05
    for m in re.finditer(r"surface effect is O\(eps\^(" + NUMBER + r")\)|shrinks only as \*\*eps\^(" + NUMBER + r")",
                         text):
        _agrees(m.group(1) or m.group(2), slopes[2], "order of the surface effect")
    assert len(re.findall(r"surface effect is O\(eps\^|shrinks only as \*\*eps\^", text)) == 2
    assert "The effect is O(h') = O(eps)" not in text
    # k_t = 0.1, depths 2-8: the full model 20-24% and the reduced solver 36-38% below -N'^0
    g = d[(d.kt == 0.1) & d.depth.between(2, 8)]
    _check(text, rf"the onset sits ({NUMBER})-({NUMBER})% \(full model\) and ({NUMBER})-({NUMBER})% \(reduced solver\)",
           [100 * (1 - g.ratio_median.max()), 100 * (1 - g.ratio_median.min()),
            100 * (1 - g.reduced_ratio_median.max()), 100 * (1 - g.reduced_ratio_median.min())], "onset at k_t = 0.1")


def test_screening_direction_states_its_miss():
    """docs/reduced_model.md: the direction of the largest nu . E' against atan mu'
    (bench_reduced_zone.csv, 15-degree bins)."""
    text = _doc("docs/reduced_model.md")
    d = _csv("bench_reduced_zone.csv")
    s = d[d.what == "screening"]
    s200 = s[(s.L == 200) & (s.kt == 0.1)].sort_values("mu_prime")
    s100 = s[(s.L == 100) & (s.kt == 0.1)].sort_values("mu_prime")
    assert (s200.angle_bin == 15).all()
    pairs = ", ".join(rf"({NUMBER}) / ({NUMBER})" for _ in range(len(s200)))
    _check(text, pairs + r" degrees for `mu' = 0.25, 0.5, 1, 2.236, 4`",
           [v for a, b in zip(s200.angle_max, np.degrees(np.arctan(s200.mu_prime))) for v in (a, b)],
           "screening angles, L = 200")
    # the eq. (29) column is atan(mu') itself
    assert np.allclose(s200.angle_eq29, np.degrees(np.arctan(s200.mu_prime)), atol=1e-3)
    miss = (s200.angle_max - s200.angle_eq29).to_numpy()
    worst = int(np.argmax(np.abs(miss)))
    assert s200.mu_prime.iloc[worst] == pytest.approx(2.236) and abs(miss[worst]) > 15  # more than a bin
    _check(text, rf"`mu' = 2.236`, which misses `atan mu'` by \*\*({NUMBER}) degrees\*\*", [miss[worst]], "worst miss")
    _check(text, rf"`mu' = 0.25` \(({NUMBER}) degrees off\)", [miss[0]], "miss at mu' = 0.25")
    _check(text, rf"At L = 100 the same five are ({NUMBER}), ({NUMBER}), ({NUMBER}), ({NUMBER}), ({NUMBER}) "
           rf"\(misses ({NUMBER}), ({NUMBER}), ({NUMBER}), ({NUMBER}), ({NUMBER}) degrees\)",
           [*s100.angle_max, *(s100.angle_max - s100.angle_eq29)], "screening angles, L = 100")
    assert "within about one bin" not in text
    # sign agreement and screened fraction
    _check(text, rf"on ({NUMBER})-({NUMBER})% of the annulus `2 <= r' <= 8` at L = 200 \(({NUMBER})-({NUMBER})% at "
           rf"L = 100\), and ({NUMBER})-({NUMBER})% of the annulus is screened",
           [100 * s200.sign_agreement.min(), 100 * s200.sign_agreement.max(), 100 * s100.sign_agreement.min(),
            100 * s100.sign_agreement.max(), 100 * s200.screened_fraction.min(), 100 * s200.screened_fraction.max()],
           "screening fractions")


def _ensemble(L: int):
    d = _csv("insensitivity.csv")
    d = d[d.L == L]
    ens = d[d.kind == "ensemble"]
    return d.set_index("run"), ens


def test_total_slip_spreads_are_two_named_ensembles():
    """3.0% is insensitivity.csv's 6 runs at dtheta = 1e-4, 2.1% bench_ladder.csv's 7 runs at
    2.5e-5; each page says which is which."""
    runs, ens = _ensemble(100)
    assert len(ens) == 6 and (ens.dtheta == 1e-4).all()
    ins = ens.total_slip.std(ddof=1) / ens.total_slip.mean()
    lad = _csv("bench_ladder.csv")
    lad100 = lad[(lad.L == 100) & (lad.role == "ladder")]
    assert lad100.ensemble_spread_total_slip.nunique() == 1
    ladder = float(lad100.ensemble_spread_total_slip.iloc[0])
    ref_dt = float(lad[(lad.L == 100) & (lad.role == "reference")].dtheta.iloc[0])
    assert ref_dt == pytest.approx(2.5e-5)
    text = _doc("docs/insensitivity.md")
    _check(text, rf"at L = 100, ({NUMBER}) \+- ({NUMBER}) in the ensemble \(mean and std of its 6 runs at "
           rf"dtheta = 1e-4: a std of ({NUMBER})%; the 7-run ensemble of `benchmarks/results/bench_ladder.csv`, at "
           rf"dtheta = 2.5e-5, has ({NUMBER})%",
           [ens.total_slip.mean(), ens.total_slip.std(ddof=1), 100 * ins, 100 * ladder], "insensitivity.md")
    text = _doc("docs/solver.md")
    _check(text, rf"round-off ensemble \(7 runs at dtheta = 2.5e-5, column `ensemble_spread_total_slip`\) is "
           rf"({NUMBER})% at L = 100. \(`insensitivity.csv`'s ensemble, 6 runs at dtheta = 1e-4, gives ({NUMBER})%",
           [100 * ladder, 100 * ins], "solver.md")
    # no page quotes a third value for the spread of the total slip at L = 100
    for doc in ("docs/solver.md", "docs/insensitivity.md", "README.md"):
        for m in re.finditer(r"std of the total slip[^.]*?(" + NUMBER + r")%", _doc(doc)):
            assert m.group(1) in ("2.1", "3.0"), (doc, m.group(0))


def test_the_coarse_step_moves_the_depths_and_the_first_tension():
    """docs/insensitivity.md and docs/reduced_model.md: dtheta = 1e-3 against the ensemble at 1e-4
    (insensitivity.csv), and the first tension at mu = 0.5, L = 100 for both steps
    (bench_migration_runs.csv; docs/results/compare_L100_mu0.5/rows.csv)."""
    runs, ens = _ensemble(100)
    x = runs.loc["dtheta=0.001"]
    mean, std = ens.mean(numeric_only=True), ens.std(ddof=1, numeric_only=True)
    z = (x[mean.index] - mean) / std
    text = _doc("docs/insensitivity.md")
    _check(text, rf"\(total slip ({NUMBER})%, ({NUMBER}) std; slipped contacts ({NUMBER}) against ({NUMBER}) \+- "
           rf"({NUMBER}); zone count ({NUMBER}) against ({NUMBER}) to ({NUMBER}); wall torque ({NUMBER}) std\), but the "
           rf"depths sit at its edge or beyond: the active zones reach depth ({NUMBER}) against ({NUMBER}) \+- "
           rf"({NUMBER}) \(({NUMBER}) std\) and the slip depth ({NUMBER}) against ({NUMBER}) \+- ({NUMBER}) \(({NUMBER}) std\)",
           [100 * (x.total_slip / mean.total_slip - 1), z.total_slip, x.n_slipped, mean.n_slipped, std.n_slipped,
            x.zones, ens.zones.min(), ens.zones.max(), z.wall_torque,
            x.zone_depth, mean.zone_depth, std.zone_depth, z.zone_depth,
            x.slip_depth, mean.slip_depth, std.slip_depth, z.slip_depth], "dtheta = 1e-3 at L = 100")
    assert z.zone_depth > 2  # so the page must not say that the late measures all stay inside
    assert "the late measures at L = 100 stay inside" not in text

    mr = _csv("bench_migration_runs.csv")
    t3 = mr[(mr.mu == 0.5) & (mr.dtheta == 1e-3)].first_tension
    rows = pd.read_csv(ROOT / "docs" / "results" / "compare_L100_mu0.5" / "rows.csv")
    tens = rows[rows.measure.str.startswith("first theta with tension") & (rows.side_a == "model, rigid walls")]
    t4 = float(tens.value_a.iloc[0])
    # the snapshot before the first with tension had none: the first tension lies in (t4 - 1, t4]
    _check(text, rf"in tension comes at theta = ({NUMBER})-({NUMBER}) with dtheta = 1e-3 .{{0,80}}?and after "
           rf"theta = ({NUMBER}), by theta = ({NUMBER}) with 1e-4", [t3.min(), t3.max(), t4 - 1, t4],
           "first tension, insensitivity.md")
    assert t4 - 1 <= t3.max() + 1  # "within one snapshot of each other"
    text = _doc("docs/reduced_model.md")
    big = mr[(mr.mu >= 0.5) & (mr.dtheta == 1e-3)].first_tension
    at_1e4 = mr[(mr.mu == 1) & (mr.dtheta == 1e-4)].first_tension
    assert mr[mr.mu <= 0.3].first_tension.isna().all()
    _check(text, rf"Contacts go into tension from theta = ({NUMBER})-({NUMBER}) on for mu >= 0.5 with dtheta = 1e-3 "
           rf"\(({NUMBER}) at mu = 1 with 1e-4; never for mu <= 0.3",
           [big.min(), big.max(), float(at_1e4.iloc[0])], "first tension, reduced_model.md")
    _check(text, rf"has its first tension after theta = ({NUMBER}), by theta = ({NUMBER}) .{{0,120}}?against "
           rf"({NUMBER})-({NUMBER}) with 1e-3", [t4 - 1, t4, t3.min(), t3.max()], "first tension at mu = 0.5, reduced_model.md")


# ---- other headline numbers --------------------------------------------------------------------

def test_reduced_onset_table():
    d = _csv("bench_reduced_onset.csv").set_index(["kt", "depth"])
    rows = _table_rows("docs/reduced_model.md", r"0\.1|0\.01|0\.001|1e-4", "Onset")
    assert len(rows) == 4
    for cells in rows:
        kt = float(cells[0])
        values = [d.loc[(kt, 2), "ratio_median"], d.loc[(kt, 2), "reduced_ratio_median"],
                  d.loc[(kt, 8), "ratio_median"], d.loc[(kt, 8), "reduced_ratio_median"]]
        for q, v in zip(cells[1:5], values):
            _agrees(q, v, f"onset table, k_t = {kt}")
        assert cells[5] == f"{d.loc[(kt, 2), 'first_dir']}, depth {d.loc[(kt, 2), 'first_depth']}"


def test_reduced_limit_errors_and_exponents():
    d = _csv("bench_reduced_limit.csv")
    runs, fits = d[d.fit.isna()], d[d.fit.notna()]
    fixed = runs[(runs.family == "fixed L") & (runs.f == 2)].sort_values("kt", ascending=False)
    scaled = runs[(runs.family != "fixed L") & (runs.f == 2)].sort_values("kt", ascending=False)

    def expo(family, f, what):
        sel = fits[(fits.family == family) & (fits.f == f) & (fits.fit == f"exponent of {what} in eps")]
        return float(sel.exponent.iloc[0])

    # the exponents the CSV states are the slopes of its own rows
    slope = np.polyfit(np.log(fixed.eps), np.log(fixed.err_interior), 1)[0]
    assert slope == pytest.approx(expo("fixed L", 2, "err_interior"), abs=1e-3)
    text = _doc("docs/reduced_model.md")
    scaled_family = scaled.family.iloc[0]
    _check(text, rf"the interior error is ({NUMBER}), ({NUMBER}), ({NUMBER}), ({NUMBER}), ({NUMBER}) for "
           rf"`k_t = 0.1, 0.03, 0.01, 0.003, 0.001`: \*\*exponent ({NUMBER})\*\* in eps \(({NUMBER}) at `f = 1.5`, "
           rf"({NUMBER}) at `f = 3`\); over all contacts, where the walls and the far corner dominate, the exponent is "
           rf"({NUMBER})-({NUMBER})",
           [*fixed.err_interior, expo("fixed L", 2, "err_interior"), expo("fixed L", 1.5, "err_interior"),
            expo("fixed L", 3, "err_interior"),
            min(expo("fixed L", f, "err_all") for f in (1.5, 2, 3)),
            max(expo("fixed L", f, "err_all") for f in (1.5, 2, 3))], "fixed L = 30")
    _check(text, rf"\(({NUMBER}), ({NUMBER}), ({NUMBER}), ({NUMBER})\), which keeps the height",
           list(scaled.L), "scaled L")
    _check(text, rf"falls only as \*\*eps\^({NUMBER})-({NUMBER})\*\* \(({NUMBER}) to ({NUMBER}) at `f = 2`\)",
           [min(expo(scaled_family, f, "err_interior") for f in (1.5, 2, 3)),
            max(expo(scaled_family, f, "err_interior") for f in (1.5, 2, 3)),
            scaled.err_interior.iloc[0], scaled.err_interior.iloc[-1]], "L ~ 1/sqrt(k_t)")
    assert (runs.xi_slip_full == 0).all()  # "No xi contact slips in any of these full runs"


def test_slip_line_decay_table():
    d = _csv("bench_reduced_zone.csv")
    decay = d[d.what == "decay"]
    labels = {"L = 200, tip (60, 60), 79-row line": (200, 0.1, 6), "L = 200, tip (60, 60)": (200, 0.1, 10),
              "L = 100, tip (30, 30), 39-row line": (100, 0.1, 10), "L = 200, k_t = 0.025": (200, 0.025, 10)}
    rows = _table_rows("docs/reduced_model.md", r"L = \d+.*", "eq. (29)")
    assert [r[0] for r in rows] == list(labels)
    for cells in rows:
        L, kt, rmax = labels[cells[0]]
        r = decay[(decay.L == L) & (decay.kt == kt) & (decay.r_max == rmax)].iloc[0]
        assert cells[1] == f"{r.r_min:g}-{r.r_max:g}"
        for q, v in zip(cells[2:5], (r.exponent, r.amplitude_over_eq29, r.exponent_eq27_solver)):
            _agrees(q.strip("*"), v, cells[0])


def test_critical_state_thresholds_and_growth():
    d = _csv("bench_reduced_stability.csv")
    t = d[d.what == "threshold"]
    finite = t[np.isfinite(t.threshold)]
    dev = float((finite.threshold / finite.threshold_eq33 - 1).abs().max())
    text = _doc("docs/reduced_model.md")
    m = _one(text, rf"Over (\d+) \(mu', beta\) pairs with a finite threshold it equals eq. \(33\)'s "
             rf"`[^`]+` within ({NUMBER}); the (\w+) others")
    assert int(m.group(1)) == len(finite)
    _agrees(m.group(2), dev, "threshold against eq. (33)")
    assert {"five": 5}.get(m.group(3)) == len(t) - len(finite)
    mins, rel = [], []
    for mu, g in finite.groupby("mu_prime"):
        i = g.threshold.idxmin()
        bc = float(g.beta_c.iloc[0])
        assert bc == pytest.approx((np.sqrt(1 + mu ** 2) - 1) / mu, rel=1e-5)
        mins += [g.loc[i, "beta"], bc]
        rel.append(abs(g.loc[i, "threshold"] * bc ** 2 - 1))
    pairs = ", ".join(rf"({NUMBER}) / ({NUMBER})" for _ in range(len(mins) // 2))
    _check(text, rf"`beta_c = \(sqrt\(1 \+ mu'\^2\) - 1\)/mu'` \({pairs}", mins, "beta_c bins")
    _check(text, rf"with the value `1/beta_c\^2` within ({NUMBER})%", [100 * max(rel)], "eq. (34)")
    grow = d[d.what == "growth at beta_c"]
    assert (grow[grow.ratio_over_threshold < 1].growth == 1).all()
    g11 = grow[grow.ratio_over_threshold == 1.1].sort_values("mu_prime").growth
    _check(text, rf"grows by ({NUMBER}), ({NUMBER}), ({NUMBER}), ({NUMBER}) in 40 iterations", list(g11), "growth")


def test_fixed_wall_limit_exponents_beside_the_sliding_ones():
    text = _doc("docs/reduced_model.md")
    fixed, sliding = _csv("bench_reduced_limit_fixed.csv"), _csv("bench_reduced_limit.csv")

    def expo(d, family, f, what):
        sel = d[(d.family == family) & (d.f == f) & (d.fit == f"exponent of {what} in eps")]
        return float(sel.exponent.iloc[0])

    runs = fixed[fixed.fit.isna()]
    fam = {"L = 30": "fixed L", "L ~ 1/sqrt(k_t)": runs[runs.family != "fixed L"].family.iloc[0]}
    rows = _table_rows("docs/reduced_model.md", r"L = 30|L ~ 1/sqrt\(k_t\)", "Slip field")
    assert len(rows) == 4
    for cells in rows:
        what = {"interior": "err_interior", "all contacts": "err_all"}[cells[1]]
        for col, d in ((2, fixed), (3, sliding)):
            for q, f in zip(cells[col].split(" / "), (1.5, 2, 3)):
                # the sliding CSV names its scaled family as the fixed-wall one does
                _agrees(q, expo(d, fam[cells[0]], f, what), f"{cells[0]} {cells[1]} f = {f}")
    f2 = runs[(runs.family == "fixed L") & (runs.f == 2)].sort_values("kt", ascending=False)
    _check(text, rf"the interior error on fixed walls is ({NUMBER}), ({NUMBER}), ({NUMBER}), ({NUMBER}), ({NUMBER})",
           list(f2.err_interior), "fixed walls, f = 2")
    s2 = sliding[sliding.fit.isna() & (sliding.family == "fixed L") & (sliding.f == 2)].sort_values("kt", ascending=False)
    ratio = f2.slip_reduced.iloc[0] / f2.slip_full.iloc[0]
    _check(text, rf"where the reduced loop slips ({NUMBER}) times as much as the full one; ({NUMBER}) times at 0.001",
           [ratio, f2.err_interior.iloc[-1] / s2.err_interior.iloc[-1]], "fixed against sliding")
    assert (f2.err_interior.to_numpy() > s2.err_interior.to_numpy()).all()  # "larger at every k_t measured"
    assert (runs.xi_slip_full == 0).all()


def test_full_model_critical_state_table_and_findings():
    from linmodel.reduced import band_gain, unstable_range

    d = _csv("bench_reduced_fullstability.csv")
    scan = d[(d.what == "beta scan") & (d.kt == 0.1)]
    text = _doc("docs/reduced_model.md")
    rows = _table_rows("docs/reduced_model.md", r"1|2\.236", "eqs. (30)-(34) in the full model")
    assert len(rows) == 13
    for cells in rows:
        mup = float(cells[0])
        b = float(cells[1].split()[0])
        r = scan[(scan.mu_prime == mup) & ((scan.beta - b).abs() < 5e-4)].iloc[0]
        _agrees(cells[1].split()[0], r.beta, "beta")
        _agrees(cells[2], r.threshold_full, f"full threshold at {b}")
        if cells[3].startswith("none"):
            assert not np.isfinite(r.threshold_eq33) and r.beta > mup
        else:
            _agrees(cells[3], r.threshold_eq33, f"eq. (33) at {b}")
            _agrees(cells[4], r.threshold_full / r.threshold_eq33, f"ratio at {b}")
        if cells[5].startswith("1 (nothing"):
            assert r.iterations_moved == 0
        else:
            _agrees(cells[5], r.rate, f"rate at {b}")
        _agrees(cells[6], r.rate_eq32, f"(1 + G)/2 at {b}")
    fft = d[np.isfinite(d.threshold_eq27_fft) & np.isfinite(d.threshold_eq33)]
    assert (fft.threshold_eq27_fft / fft.threshold_eq33 - 1).abs().max() < 1e-5  # "to the CSV's six digits"
    assert scan.groupby("mu_prime").size().eq(15).all()
    pos = scan[(scan.beta > 0) & (scan.beta < scan.mu_prime / 2)]
    fin = pos[np.isfinite(pos.threshold_full)]
    _check(text, rf"`0 < beta < mu'/2` the full model's threshold is eq. \(33\)'s within ({NUMBER})%",
           [100 * (fin.threshold_full / fin.threshold_eq33 - 1).abs().max()], "within")
    (miss,) = pos[~np.isfinite(pos.threshold_full)].itertuples()
    _check(text, rf"except at beta = ({NUMBER}) \(`mu' = 1`\), where eq. \(33\)'s ({NUMBER}) is just below the ({NUMBER})",
           [miss.beta, miss.threshold_eq33, miss.peak_over_mean_max], "out of reach")
    mins = []
    for mup in (1.0, 2.236):
        g = scan[scan.mu_prime == mup]
        k = g.threshold_full.idxmin()
        mins += [g.threshold_full[k], g.beta[k]]
    _check(text, rf"minimum over the grid is ({NUMBER}) at beta = ({NUMBER}) for `mu' = 1` and ({NUMBER}) at beta = "
           rf"({NUMBER}) for `mu' = 2.236`, against eq. \(34\)'s `1/beta_c\^2` = ({NUMBER}) and ({NUMBER}) at ({NUMBER}) "
           rf"and ({NUMBER})", mins + [1 / scan[scan.mu_prime == m].beta_c.iloc[0] ** 2 for m in (1.0, 2.236)]
           + [scan[scan.mu_prime == m].beta_c.iloc[0] for m in (1.0, 2.236)], "minimum")
    edges, reach = [], []
    for mup in (1.0, 2.236):
        g = scan[scan.mu_prime == mup]
        lo, hi = unstable_range(g.ratio.iloc[0], mup)
        edges += [lo, hi]
        inside = g[(g.beta > lo) & (g.beta < hi)]
        assert (inside.iterations_moved == 40).all()  # grows at every slope inside
        assert (g[g.beta < lo].iterations_moved == 0).all()  # nothing below, negative beta included
        reach.append(g[g.iterations_moved > 0].beta.max())
    _check(text, rf"growing range at ({NUMBER})-({NUMBER}) \(`mu' = 1`\) and ({NUMBER})-({NUMBER})", edges, "edges")
    _check(text, rf"to ({NUMBER}) \(`mu' = 1`\) and ({NUMBER}) \(", reach, "reach")
    inside = scan[(scan.beta > 0) & (scan.threshold_eq33 < scan.ratio)]
    dev = inside.rate / inside.rate_eq32 - 1
    _check(text, rf"from ({NUMBER})% below to ({NUMBER})% above it", [-100 * dev.min(), 100 * dev.max()], "rate")
    assert (d.xi_broken.fillna(0) == 0).all()
    grow = d[d.what == "growth at beta_c"].sort_values("mu_prime")
    assert (grow[grow.ratio_over_threshold < 1].iterations_moved == 0).all()
    g101 = list(grow[grow.ratio_over_threshold == 1.01].growth)
    g11 = list(grow[grow.ratio_over_threshold == 1.1].growth)
    _check(text, rf"at 1.01 the peak grows by ({NUMBER}) \(`mu' = 1`\) and ({NUMBER}) \(`mu' = 2.236`\) in 40 "
           rf"iterations, at 1.1 by ({NUMBER}) and ({NUMBER})", g101 + g11, "around the threshold")
    bc = scan[(scan.mu_prime == 2.236) & ((scan.beta - 0.6354) .abs() < 1e-3)].iloc[0]
    _check(text, rf"FFT loop grows by ({NUMBER}) in 40 iterations at beta_c, `mu' = 2.236`, where the full loop grows by "
           rf"({NUMBER})", [bc.growth_eq27_fft, bc.growth], "eq. (27) loop against the full loop")
    conv = d[d.what == "convergence"]
    c = conv[conv.mu_prime == 2.236]
    vals = [r.threshold_full / r.threshold_eq33 for w in (2, 4) for r in c[c.width == w].sort_values("kt", ascending=False)
            .itertuples()]
    _check(text, rf"\(`mu' = 2.236`\) the full threshold over eq. \(33\)'s is ({NUMBER}), ({NUMBER}), ({NUMBER}) "
           rf"\(w = 2\) and ({NUMBER}), ({NUMBER}), ({NUMBER}) \(w = 4\)", vals, "convergence at beta_c")
    e = conv[(conv.mu_prime == 1.0) & (conv.width == 4)].sort_values("kt", ascending=False)
    ratio = e.threshold_full / e.threshold_eq33
    slope = np.polyfit(np.log(e.eps), np.log(1 - ratio), 1)[0]
    G_full = e.threshold_full / (e.threshold_full - 1)
    _check(text, rf"it is ({NUMBER}), ({NUMBER}), ({NUMBER}) \(w = 4\): the deficit closes, slowly, about as "
           rf"\*\*eps\^({NUMBER})\*\*", list(ratio) + [slope], "convergence near the edge")
    _check(text, rf"\(G = ({NUMBER})\): the full model's G, read back from its threshold, exceeds eq. \(32\)'s by "
           rf"({NUMBER}), ({NUMBER}), ({NUMBER})", [e.gain_eq32.iloc[0]] + list(G_full - e.gain_eq32), "G")
    small = d[(d.what == "beta scan") & (d.kt == 0.01)]
    assert small.groupby("mu_prime").size().eq(15).all() and (small.n_j == 405).all()
    sp = small[(small.beta > 0) & (small.beta < small.mu_prime / 2)]
    near = [g[(g.beta / g.mu_prime - 0.85).abs() < 0.01].iloc[0] for _, g in small.groupby("mu_prime")]
    near01 = [g[(g.beta / g.mu_prime - 0.85).abs() < 0.01].iloc[0] for _, g in scan.groupby("mu_prime")]
    _check(text, rf"for `0 < beta < mu'/2` the threshold is eq. \(33\)'s within ({NUMBER})%; at `0.85 mu'` it is "
           rf"({NUMBER}) and ({NUMBER}) of it \(({NUMBER}) and ({NUMBER}) at `k_t = 0.1`\)",
           [100 * (sp.threshold_full / sp.threshold_eq33 - 1).abs().max()]
           + [r.threshold_full / r.threshold_eq33 for r in near + near01], "k_t = 0.01 scan")
    assert not np.isfinite(small[small.beta > small.mu_prime].threshold_full).any()  # "no finite threshold is left"
    ends = [g[g.iterations_moved > 0].sort_values("beta").iloc[-1] for _, g in small.groupby("mu_prime")]
    _check(text, rf"growing range now ends at ({NUMBER}) \(`mu' = 1`, where the peak grows only by ({NUMBER}) in 40 "
           rf"iterations\) and ({NUMBER}) \(`mu' = 2.236`\), against eq. \(33\)'s ({NUMBER}) and ({NUMBER})",
           [ends[0].beta, ends[0].growth, ends[1].beta, edges[1], edges[3]], "k_t = 0.01 range")
    for _, g in small.groupby("mu_prime"):
        lo, hi = unstable_range(g.ratio.iloc[0], g.mu_prime.iloc[0])
        assert (g[(g.beta > lo) & (g.beta < hi)].iterations_moved == 40).all()
        assert (g[g.beta < lo].iterations_moved == 0).all()
    neg = scan[(scan.mu_prime == 2.236) & (scan.beta < 0)].sort_values("beta")
    trough_eq27, trough_full = [], []
    for r in neg.itertuples():
        G = abs(float(band_gain(r.beta, 2.236)))
        m = 1 / r.peak_over_mean_max
        A = (r.threshold_full - 1) / (1 - r.threshold_full * m)
        trough_eq27.append((1 + G) / G)
        trough_full.append(1 + A * m)
    _check(text, rf"\(thresholds ({NUMBER}) and ({NUMBER}) at beta = ({NUMBER}) and ({NUMBER})\)",
           list(neg.threshold_full) + list(neg.beta), "negative slopes")
    _check(text, rf"\(1 \+ \|G\|\)/\|G\|`, ({NUMBER}) and ({NUMBER})\), which eq. \(33\), a condition on the peak, "
           rf"leaves out; the full model reaches it at ({NUMBER}) and ({NUMBER})", trough_eq27 + trough_full, "troughs")


def test_migration_table_and_its_sensitivity():
    d = _csv("bench_migration.csv")
    base = d[d.dtheta == 1e-3].set_index("mu")
    cols = ["mu_prime", "beta_c", "theta_zones", "beta_late", "drift_early", "drift_late", "migration_distance",
            "migration_per_length"]
    rows = _table_rows("docs/reduced_model.md", r"0\.1|0\.3|0\.5|1\.0", "Migration of zones against mu")
    assert [float(r[0]) for r in rows] == list(base.index)
    for cells in rows:
        r = base.loc[float(cells[0])]
        for q, c in zip(cells[1:9], cols):
            _agrees(q, r[c], f"migration table, mu = {cells[0]}, {c}")
    text = _doc("docs/reduced_model.md")
    _agrees(_one(text, rf"largest std: ({NUMBER}) in the distance at mu = 0.5").group(1),
            base.migration_distance_std.max(), "largest std")
    assert base.migration_distance_std.idxmax() == 0.5

    def change(mu, dt, col):
        a = d[(d.mu == mu) & (d.dtheta == dt)][col].iloc[0]
        return 100 * abs(a / base.loc[mu, col] - 1), a

    c = {k: change(0.5, 2e-3, k) for k in ("beta_late", "drift_late", "migration_per_length", "drift_early")}
    _check(text, rf"at mu = 0.5, 2e-3 against 1e-3 changes the tilt by ({NUMBER})%, the late drift by ({NUMBER})% "
           rf"and the per-length migration by ({NUMBER})%, but the early drift by ({NUMBER})% \(({NUMBER}) against "
           rf"({NUMBER})\)",
           [c["beta_late"][0], c["drift_late"][0], c["migration_per_length"][0], c["drift_early"][0],
            c["drift_early"][1], base.loc[0.5, "drift_early"]], "dtheta at mu = 0.5")
    c = {k: change(1.0, 1e-4, k) for k in ("beta_late", "drift_late", "migration_distance")}
    _check(text, rf"at mu = 1, 1e-4 against 1e-3 changes the tilt by ({NUMBER})% \(({NUMBER})\), the late drift by "
           rf"({NUMBER})% \(({NUMBER})\) and the distance by ({NUMBER})% \(({NUMBER})\)",
           [v for k in ("beta_late", "drift_late", "migration_distance") for v in c[k]], "dtheta at mu = 1")
    ratio = base.beta_late / base.beta_c
    _check(text, rf"tracks `beta_c\(mu'\)` of the stability analysis at ({NUMBER})-({NUMBER})% of it",
           [100 * ratio.min(), 100 * ratio.max()], "tilt over beta_c")


def test_insensitivity_onsets_and_total_slips():
    text = _doc("docs/insensitivity.md")
    r100, e100 = _ensemble(100)
    r30, e30 = _ensemble(30)
    assert e100.onset.std(ddof=1) < 1e-15 and e30.onset.std(ddof=1) < 1e-15  # "agrees to 5e-16"

    def rel(runs, run, col="onset"):
        return 100 * (runs.loc[run, col] / runs.loc["paper", col] - 1)

    _check(text, rf"Against the paper's ({NUMBER}) at L = 100 \(({NUMBER}) at L = 30\): fixed walls ({NUMBER})% "
           rf"\(({NUMBER})%\), alpha0 = 57 / 63 ({NUMBER})% / ({NUMBER})% \(({NUMBER})% / ({NUMBER})% at L = 30\), "
           rf"phi_g = -12 / -18 ({NUMBER})% / ({NUMBER})%",
           [r100.loc["paper", "onset"], r30.loc["paper", "onset"], rel(r100, "walls=fixed"), rel(r30, "walls=fixed"),
            rel(r100, "alpha0=57"), rel(r100, "alpha0=63"), rel(r30, "alpha0=57"), rel(r30, "alpha0=63"),
            rel(r100, "phig=-12"), rel(r100, "phig=-18")], "onsets")
    mean, std = e100.total_slip.mean(), e100.total_slip.std(ddof=1)
    vals = []
    for run in ("walls=fixed", "alpha0=57", "alpha0=63", "phig=-12", "phig=-18"):
        x = r100.loc[run, "total_slip"]
        vals += [x, 100 * (x / mean - 1), abs(x - mean) / std]
    _check(text, rf"fixed walls give ({NUMBER}) \(({NUMBER})%, ({NUMBER}) std\), alpha0 = 57 / 63 give ({NUMBER}) "
           rf"\(({NUMBER})%, ({NUMBER}) std\) / ({NUMBER}) \(({NUMBER})%, ({NUMBER}) std\), phi_g = -12 / -18 give "
           rf"({NUMBER}) \(({NUMBER})%, ({NUMBER}) std\) / ({NUMBER}) \(({NUMBER})%, ({NUMBER}) std\)",
           vals, "total slips at L = 100")
    m30 = e30.total_slip.mean()
    _check(text, rf"At L = 30 \(({NUMBER}) \+- ({NUMBER})\) the changes are ({NUMBER})%, ({NUMBER})% / ({NUMBER})%, "
           rf"({NUMBER})% / ({NUMBER})%",
           [m30, e30.total_slip.std(ddof=1)] + [100 * (r30.loc[r, "total_slip"] / m30 - 1) for r in
                                                ("walls=fixed", "alpha0=57", "alpha0=63", "phig=-12", "phig=-18")],
           "total slips at L = 30")


def test_graded_loop_table():
    """docs/solver.md's table is bench_target.csv's three rows at L = 100."""
    t = _csv("bench_target.csv")
    t = t[t.L == 100]
    rows = {r[0]: r for r in _table_rows("docs/solver.md", r"field at theta = 5.*|the same within 0\.1%|1%, and .*")}
    assert len(rows) == 3
    (r1, r2, r3) = rows.values()
    a = t[(t.field_tol == 0.01) & ~t.late].iloc[0]
    _check(" | ".join(r1), rf"dtheta ({NUMBER}): ({NUMBER}) s, ({NUMBER}) solves, ({NUMBER})% \| dtheta ({NUMBER}), "
           rf"grading ({NUMBER}), dtheta_min 1e-3: ({NUMBER}) s, ({NUMBER}) solves, ({NUMBER})% \| ({NUMBER})x",
           [a.uniform_dtheta, a.uniform_seconds, a.uniform_solves, 100 * a.uniform_field_err_det, a.graded_dtheta,
            a.graded_grading, a.graded_seconds, a.graded_solves, 100 * a.graded_field_err_det,
            a.speedup_graded_vs_uniform], "table row 1")
    b = t[(t.field_tol == 0.001) & ~t.late].iloc[0]
    assert b.uniform_method == "fast" and b.uniform_dtheta == 1e-3
    _check(" | ".join(r2), rf"\(fast\): ({NUMBER}) s, ({NUMBER})% \| dtheta ({NUMBER}), grading ({NUMBER}): "
           rf"({NUMBER}) s, ({NUMBER}) solves, ({NUMBER})% \| ({NUMBER})x",
           [b.uniform_seconds, 100 * b.uniform_field_err_det, b.graded_dtheta, b.graded_grading, b.graded_seconds,
            b.graded_solves, 100 * b.graded_field_err_det, b.speedup_graded_vs_uniform], "table row 2")
    c = t[(t.field_tol == 0.01) & t.late].iloc[0]
    assert c.uniform_method == "direct"
    _check(" | ".join(r3), rf"dtheta ({NUMBER}) \(direct\): ({NUMBER}) s \| dtheta ({NUMBER}), grading ({NUMBER}): "
           rf"({NUMBER}) s \| ({NUMBER})x",
           [c.uniform_dtheta, c.uniform_seconds, c.graded_dtheta, c.graded_grading, c.graded_seconds,
            c.speedup_graded_vs_uniform], "table row 3")
    lad = _csv("bench_ladder.csv")
    coarse = lad[(lad.L == 100) & (lad.method == "graded") & (lad.dtheta >= 0.2)].total_slip20_dev
    _check(_doc("docs/solver.md"), rf"total slip at theta = 20 is ({NUMBER})-({NUMBER})% low with graded steps of "
           rf"0.2 or more", [100 * coarse.min(), 100 * coarse.max()], "coarse graded steps")


def test_memory_of_the_step():
    m = _csv("bench_memory.csv")
    cf = m[(m.order == "coarse then fine") & (m.switch_theta == 4.9)].iloc[0]
    fc = m[(m.order == "fine then coarse") & (m.switch_theta == 4.9)].iloc[0]
    uc, uf = m[m.order == "uniform 0.004"].iloc[0], m[m.order == "uniform 0.000125"].iloc[0]
    _check(_doc("docs/solver.md"), rf"the two differ by ({NUMBER}), both are ({NUMBER}) from a run at 3.1e-5, and the "
           rf"first takes ({NUMBER}) solves instead of ({NUMBER}). Fine steps up to 4.9 and coarse ones after it keep "
           rf"most of the coarse error \(({NUMBER}); coarse all the way: ({NUMBER})\)",
           [cf.diff_vs_uniform_fine, uf.field_err_theta5, cf.solves, uf.solves, fc.field_err_theta5,
            uc.field_err_theta5], "bench_memory")


def test_stepper_and_solver_timings():
    lad = _csv("bench_ladder.csv")
    lad = lad[lad.role == "ladder"].set_index(["L", "method", "dtheta"])
    vals = [lad.loc[(L, meth, dt), "seconds"] for dt in (0.004, 0.008) for L in (30, 100)
            for meth in ("fast", "direct")]
    _check(_doc("docs/dem_protocol.md"), rf"\(({NUMBER}) s against ({NUMBER}) s, ({NUMBER}) s against ({NUMBER}) s\); "
           rf"at 6 \(8e-3\) it wins at L = 30 \(({NUMBER}) s against ({NUMBER}) s\) and loses at L = 100 "
           rf"\(({NUMBER}) s against ({NUMBER}) s\)", vals, "fast against direct")
    s = _csv("bench_solvers.csv")
    s = s[s.L == 100]
    chol, splu = s[s.solver == "cholmod"].solve_ms.min(), s[s.solver == "splu"].solve_ms.min()
    _check(_doc("README.md"), rf"one solve at L = 100 takes ({NUMBER}) ms against SuperLU's ({NUMBER}) ms",
           [chol, splu], "README solve times")
    _check(_doc("docs/dem_protocol.md"), rf"Solves ({NUMBER}) times faster than SuperLU at L = 100",
           [splu / chol], "CHOLMOD speed-up")
    big = _csv("bench_big.csv")
    _check(_doc("docs/solver.md"), rf"L = 300 holds ({NUMBER}) columns", [big[big.L == 300].fast_response_columns.iloc[0]],
           "response columns at L = 300")


def test_dem_rate_numbers():
    """docs/dem_protocol.md and the README: halving YADE's rate at L = 100 (yade_rate_L100.csv)."""
    r = _csv("yade_rate_L100.csv")
    moved = r[~r.quasi_static]
    window = moved[moved.measure == "zone angle to eta, window (12, 14]"]
    _check(_doc("docs/dem_protocol.md"), rf"halving it moves ({NUMBER}) of the ({NUMBER}) measures of the rate "
           rf"benchmark by less than a third of their tolerance, while the zone angle of the window \(12, 14\] moves by "
           rf"({NUMBER}) degrees", [int(r.quasi_static.sum()), len(r), float(window.movement.iloc[0])], "YADE rate")
    assert (r.movement_over_width[r.quasi_static] < 1 / 3).all()
    header = (RESULTS / "yade_rate_L100.csv").read_text().splitlines()
    end = float(re.search(r"compared up to theta = (" + NUMBER + ")", " ".join(header)).group(1))
    _check(_doc("README.md"), rf"halving it \(a run to theta = ({NUMBER})\)", [end], "half-rate run")


def test_fig4s_verdict_numbers():
    """README "The paper's scenes": Fig. 4's onsets, which pair meets the 1% target, and the model's
    zone-angle spread, from the rows of docs/results/compare_L100_mu0.1/summary.json (E, 2u and each
    side's u)."""
    s = json.loads((ROOT / "docs" / "results" / "compare_L100_mu0.1" / "summary.json").read_text())
    rows = {(c["a"], c["b"], r["measure"]): r for c in s["comparisons"] for r in c["rows"]}
    onset, robust = "onset theta", "robust onset theta (a tenth of the first slip's row)"
    zone = "mean zone angle over windows ending 14-20"
    y, yr = rows[("model, rigid walls", "YADE", onset)], rows[("model, rigid walls", "YADE", robust)]
    lo, lr = rows[("model, rigid walls", "LIGGGHTS", onset)], rows[("model, rigid walls", "LIGGGHTS", robust)]
    e, er = rows[("YADE", "LIGGGHTS", onset)], rows[("YADE", "LIGGGHTS", robust)]
    ladder = _csv("dem_rate_ladder_L100_mu0.1.csv")
    ladder = ladder[ladder.engine == "liggghts"]
    text = _doc("README.md")
    _check(text, rf"Over its runs YADE's\s+first contact reaches its limit ({NUMBER})% before the model's and its robust "
           rf"onset comes\s+"
           rf"({NUMBER})% before the model's \(inside the bound its own variants set, 2u = ({NUMBER})% and ({NUMBER})%: half\s+"
           rf"the rate, the other damping and the round-off move them\)",
           [-100 * y["diff"], -100 * yr["diff"], 200 * y["u"], 200 * yr["u"]], "Fig. 4 YADE")
    land = _csv("yade_landing_L100_mu0.1.csv").set_index("history")
    short = land[np.isclose(land.yade_damping_elastic.astype(float), 0.1)]
    _check(text, rf"with the short landing step it came ({NUMBER})% after the model's with the report's\s+rows and "
           rf"({NUMBER})% before it with rows every 0.002",
           [100 * short.loc["the comparison's"].onset_rel, -100 * short.loc["every 0.002"].onset_rel], "Fig. 4 short step")
    _check(text, rf"LIGGGHTS' first contact reaches its limit\s+({NUMBER})% before the model's \(its reference run "
           rf"({NUMBER})%\) and its robust onset ({NUMBER})% after it \(its\s+runs settled to 1e-7, above\); its "
           rf"variants spread the robust onset by u = ({NUMBER})%, just inside\s+the 1% target \(with the half-rate run "
           rf"alone it was 1.16%, and the row was not determined\).\s+Between the engines the onsets differ by "
           rf"({NUMBER})% and ({NUMBER})%. LIGGGHTS' first slip scatters from\s+run to run by more than its variants' "
           rf"u = ({NUMBER})% say: the rate ladder puts it ({NUMBER})%, ({NUMBER})%,\s+({NUMBER})% and ({NUMBER})% early",
           [-100 * lo["diff"], -100 * lo["diff_ref"], 100 * lr["diff"], 100 * lr["u_b"], -100 * e["diff"],
            100 * er["diff"], 100 * lo["u_b"]] + list(-100 * ladder.fine_rel), "Fig. 4 LIGGGHTS")
    assert list(ladder.rate_factor) == [1.0, 0.5, 0.25, 0.125] and (ladder.fine_rel < 0).all()
    _check(_doc("docs/dem_protocol.md"), rf"but over its three\s+runs, the report's E, it comes ({NUMBER})% early and "
           rf"the row fails; the rate ladder's four rates\s+scatter it from ({NUMBER})% to ({NUMBER})% early",
           [-100 * lo["diff"], -100 * ladder.fine_rel.max(), -100 * ladder.fine_rel.min()], "dem_protocol Fig. 4 LIGGGHTS")
    _check(text, rf"contacts turned by 1e-6 xi\): u = ({NUMBER}) degrees for the mean over the windows "
           rf"ending at theta 14-20", [rows[("model, rigid walls", "YADE", zone)]["u_a"]], "Fig. 4 zone spread")
    assert y["status"] == yr["status"] == lr["status"] == e["status"] == er["status"] == "pass"
    assert lo["status"] == "fail" and abs(lo["diff"]) > max(lo["target"], 2 * lo["u"])
    assert y["diff"] < 0 and yr["diff"] < 0 and lo["diff"] < 0 < lr["diff"] and e["diff"] < 0 < er["diff"]
    assert lr["u_b"] < lr["target"] and len(s["variants"]["LIGGGHTS"]) == 2  # the round-off run decides it
    # "every other onset is within the 1% target on every pair" (the target for Fig. 4)
    onsets = [r for (a, b, m), r in rows.items() if m in (onset, robust)]
    missed = {(a, b) for (a, b, m), r in rows.items() if m in (onset, robust) and abs(r["diff"]) > r["target"]}
    assert len(onsets) == 10 and missed == {("model, rigid walls", "LIGGGHTS"), ("model, k_w = 100", "LIGGGHTS")}
    assert all(rows[p + (onset,)]["diff"] < -0.01 for p in missed) and all(r["target"] == 0.01 for r in onsets)
    assert ("one row fails, LIGGGHTS' first contact's onset against the model (both wall variants); every other onset "
            "is within the 1% target on every pair.") in text
    assert s["driving"]["yade"] == dem_reference.get_engine("yade").driving


def test_yade_damping_lead():
    """README and docs/dem_protocol.md: at theta = 2 YADE's T field is the model's at theta + lead
    (yade_damping_L100.csv, yade_damping_L30.csv, column T_lead_theta2)."""
    lead = {L: _csv(f"yade_damping_L{L}.csv") for L in (100, 30)}
    lead = {L: d[d.engine == "yade"].set_index("yade_damping_elastic").T_lead_theta2 for L, d in lead.items()}
    _check(_doc("README.md"), rf"its T field is the model's at theta \+ ({NUMBER}) at L = 100", [lead[100][0.3]],
           "README lead")
    _check(_doc("docs/dem_protocol.md"), rf"at theta = 2 YADE's T field is the model's at theta \+ ({NUMBER}) "
           rf"\(L = 100\) and \+ ({NUMBER}) \(L = 30\) at 0.3, \+ ({NUMBER}) and - ({NUMBER}) at 0.1",
           [lead[100][0.3], lead[30][0.3], lead[100][0.1], -lead[30][0.1]], "dem_protocol lead")


def test_elastic_walls_onset():
    """docs/conventions.md: walls 100 times stiffer than k_n against rigid walls (model_variants_L30_mu0.5.csv)."""
    v = _csv("model_variants_L30_mu0.5.csv")
    onset = v[v.measure == "onset theta"].set_index("run").value.astype(float)
    rel = 100 * (onset["model, k_w = 100"] / onset["model, rigid walls"] - 1)
    text = _doc("docs/conventions.md")
    m = _one(text, rf"onset to ({NUMBER})% \(at L = 30 the model with `kw=100` is ({NUMBER})% late", "conventions")
    _agrees(m.group(2), rel, "k_w = 100 onset at L = 30")
    assert 0 < rel <= float(m.group(1))  # the bound quoted for L = 20 and 30 holds at L = 30


def test_speed_of_the_model_table():
    """README "Speed of the model": each scene's medians, the ratios to the kernel and the
    extrapolated direct loop from its bench_kernel CSV, the kernel's identity with the NumPy
    path, and the profile shares from the profile CSVs."""
    text = _doc("README.md")
    for label, name in (("paper, L = 100, mu = 0.5, theta 0-20", "bench_kernel_paper.csv"),
                        ("Fig. 4, L = 100, mu = 0.1, theta 0-5", "bench_kernel_fig4_theta5.csv")):
        d = _csv(name).set_index("variant")
        k = d.loc["numba", "seconds_median"]
        cells = [k, d.loc["numpy", "seconds_median"], d.loc["numpy", "seconds_median"] / k,
                 d.loc["base", "seconds_median"], d.loc["base", "seconds_median"] / k,
                 d.loc["direct", "seconds_extrapolated"], d.loc["direct", "seconds_extrapolated"] / k]
        pattern = (rf"\| {re.escape(label)} \| ({NUMBER}) s[^|]*\| ({NUMBER}) s \(({NUMBER})x\) \| ({NUMBER}) s "
                   rf"\(({NUMBER})x\) \| ({NUMBER}) s \(({NUMBER})x\) \| `benchmarks/results/{re.escape(name)}` \|")
        _check(text, pattern, cells, label)
        row = d.loc["numba"]
        assert row["max_rel_diff_Psi"] == row["max_rel_diff_N"] == row["max_rel_diff_T"] == 0, name
        assert all(bool(row[c]) for c in d.columns if c.endswith("_identical")), name
    least = min(float(x) for x in _csv("bench_kernel_paper.csv").set_index("variant").loc["numba", "seconds"].split(";"))
    _check(text, rf"\| 23.7 s \(({NUMBER}) s least loaded\)", [least], "least loaded")
    share = {n: _csv(f"profile_{n}_numba.csv").set_index("function")["share_of_total"] for n in ("paper", "fig4")}
    solve = "~:0(<method 'solve' of 'SuperLU' objects>)"
    loop = "kernel.py:49(candidate_steps)"
    _check(text, rf"At the paper scene the response columns' sparse solves \(SuperLU\) take ({NUMBER})% of the time "
           rf"and the compiled candidate loop ({NUMBER})%; at Fig. 4's \(theta 0-8\) the compiled loop takes ({NUMBER})%, "
           rf"the solves ({NUMBER})%", [100 * share["paper"][solve], 100 * share["paper"][loop],
                                        100 * share["fig4"][loop], 100 * share["fig4"][solve]], "profile shares")


def _roofline(name: str):
    """(the run's row, the kernel's add at the largest size, the fastest rate at any size) of a
    bench_kernel roofline CSV."""
    d = _csv(name)
    kern = d[(d.part == "ceiling") & d.variant.str.startswith("kernel.add_columns")]
    late = kern[kern.candidates == kern.candidates.max()].iloc[0]
    return d[d.part == "run"].iloc[0], late, d[d.part == "ceiling"].entries_per_s.max(), d


def test_speed_of_the_model_at_L300():
    """README: the L = 300 run's time and peak memory from bench_kernel_L300.csv."""
    row = _csv("bench_kernel_L300.csv").set_index("variant").loc["numba"]
    _check(_doc("README.md"), rf"At L = 300 \(mu = 0.5, theta 0-20\) the kernel took ({NUMBER}) s with a peak memory "
           rf"of ({NUMBER}) MB", [row["seconds_median"], row["peak_mb_max"]], "L = 300")
    assert row["repeats"] == 3 and row["peak_mb_max"] < 4096
    _check(_doc("README.md"), rf"under the 4 GB target, ({NUMBER}) times the 120 s one", [row["seconds_median"] / 120],
           "L = 300 against its target")
    run, late, best, _ = _roofline("bench_kernel_roofline_L300.csv")
    assert run.L == 300 and run.mu == 0.5 and run.steps_computed == row["steps_computed"]
    _check(_doc("README.md"), rf"Its candidate loop adds ({NUMBER}) column entries .{{0,120}}?\): ({NUMBER}) s at the "
           rf"kernel's late-size rate measured beside it, ({NUMBER}) s at its fastest",
           [run.column_entries, run.column_entries / late.entries_per_s,
            run.column_entries / best], "L = 300 roofline")
    share = _csv("profile_L300_numba.csv").set_index("function")["share_of_total"]
    _check(_doc("README.md"), rf"gives the response columns' sparse solves \(SuperLU\) ({NUMBER})% of the time and the "
           rf"compiled candidate loop ({NUMBER})%", [100 * share["~:0(<method 'solve' of 'SuperLU' objects>)"],
                                                    100 * share["kernel.py:49(candidate_steps)"]], "L = 300 profile")


def test_speed_of_the_model_over_fig4s_whole_range():
    """README: Fig. 4's theta 0-20 kernel median, time per step and peak memory from
    bench_kernel_fig4_full.csv, and the ratio to the 60 s target."""
    row = _csv("bench_kernel_fig4_full.csv").set_index("variant").loc["numba"]
    _check(_doc("README.md"), rf"Over Fig. 4's whole range \(theta 0-20\) the kernel took a median of ({NUMBER}) s of "
           rf"three runs \(({NUMBER}) us per step, ({NUMBER}) MB peak\)",
           [row["seconds_median"], row["us_per_step"], row["peak_mb_max"]], "Fig. 4 whole range")
    assert row["repeats"] == 3 and 2.3 < row["seconds_median"] / 60 < 2.7  # "two and a half times"


def test_tracked_migration_table():
    """docs/reduced_model.md: every row of the tracked-migration table (mean ± std over the four
    variants) from bench_migration_tracked.csv, and the first tensions quoted from the runs."""
    text = _doc("docs/reduced_model.md")
    d = _csv("bench_migration_tracked.csv")
    cols = [("tracked_beta", 2), ("tilt_over_beta_c", 2), ("tracked_motion", 2), ("tracked_growth", 2),
            ("tracked_births", 1), ("triangle_width", 1), ("shift_drift_late", 2)]
    for _, r in d.iterrows():
        pattern = (rf"\| {r['mu']:g} \| ({NUMBER}) \| ({NUMBER}) \| ({NUMBER}) ± ({NUMBER}) \| ({NUMBER}) \| "
                   rf"({NUMBER}) ± ({NUMBER}) \| ({NUMBER}) ± ({NUMBER}) \| ({NUMBER}) ± ({NUMBER}) \| "
                   rf"({NUMBER}) ± ({NUMBER}) \| ({NUMBER}) ± ({NUMBER}) \|")
        values = [r["mu_prime"], r["beta_c"]]
        for c, _digits in cols:
            values += [r[c]] if c == "tilt_over_beta_c" else [r[c], r[c + "_std"]]
        _check(text, pattern, values, f"migration row mu = {r['mu']:g}")
    runs = _csv("bench_migration_tracked_runs.csv")
    late = runs[runs["mu"] >= 0.5]["first_tension"]
    _check(text, rf"from theta ({NUMBER})-({NUMBER}) at mu >= 0.5", [late.min(), late.max()], "first tension")
    one = runs[runs["mu"] == 1.0]["first_tension"]
    _check(text, rf"the first tension comes at ({NUMBER})-({NUMBER}): two variants", [one.min(), one.max()],
           "first tension at mu = 1")


def test_dem_rate_ladder_at_low_friction():
    """docs/dem_protocol.md: each engine's onset, robust onset and first-slip row's T at each rate
    of the ladder (dem_rate_ladder_L100_mu0.1.csv), and what the ladder as first made
    (dem_rate_ladder_L100_mu0.1_settle1e-5.csv) had."""
    text = _doc("docs/dem_protocol.md")

    def by_engine(d):
        return [d[d.engine == e].sort_values("rate_factor", ascending=False) for e in ("yade", "liggghts")]

    y, lg = by_engine(_csv("dem_rate_ladder_L100_mu0.1.csv"))
    y0, lg0 = by_engine(_csv("dem_rate_ladder_L100_mu0.1_settle1e-5.csv"))
    assert list(y.rate_factor) == list(lg.rate_factor) == [1, 0.5, 0.25, 0.125]
    _check(text, rf"YADE's first slip comes ({NUMBER})%, ({NUMBER})%, ({NUMBER})% and ({NUMBER})%\s+early: within 1% "
           rf"at every rate", list(-100 * y.fine_rel), "YADE onsets")
    assert (y.fine_rel.abs() < 0.01).all() and (y.fine_rel < 0).all()
    _check(text, rf"LIGGGHTS' comes ({NUMBER})%, ({NUMBER})%, ({NUMBER})%\s+and ({NUMBER})% early: within 1% at two "
           rf"of the four rates", list(-100 * lg.fine_rel), "LIGGGHTS onsets")
    assert (lg.fine_rel < 0).all() and (lg.fine_rel.abs() < 0.01).sum() == 2
    _check(text, rf"by ({NUMBER})%, ({NUMBER})%, ({NUMBER})% and ({NUMBER})% \(YADE, relative L2\) and ({NUMBER})%, "
           rf"({NUMBER})%,\s+({NUMBER})% and ({NUMBER})% \(LIGGGHTS\)",
           list(100 * y.row_T_rel_l2) + list(100 * lg.row_T_rel_l2), "row T")
    _check(text, rf"what is left, ({NUMBER})%, is not dynamic", [100 * y.row_T_rel_l2.min()], "YADE's row T left")
    assert (y.row_T_rel_l2 > 0.01).all() and lg.row_T_rel_l2.iloc[-1] < 0.01 < lg.row_T_rel_l2.iloc[-2]
    assert list(lg.row_T_rel_l2) == sorted(lg.row_T_rel_l2, reverse=True)  # "it falls with the rate"
    r, rl = list(100 * y.robust_rel), list(100 * lg.robust_rel)
    _check(text, rf"is ({NUMBER})% late, ({NUMBER})% and\s+({NUMBER})% early and ({NUMBER})% late for YADE, and "
           rf"({NUMBER})% early, ({NUMBER})%, ({NUMBER})% and ({NUMBER})% late for\s+LIGGGHTS",
           [r[0], -r[1], -r[2], r[3], -rl[0], rl[1], rl[2], rl[3]], "robust onsets")
    assert r[0] > 0 > r[1] and r[2] < 0 < r[3] and rl[0] < 0 < min(rl[1:])
    f0 = list(100 * lg0.fine_rel)
    _check(text, rf"had\s+YADE's first slip ({NUMBER})%, ({NUMBER})%, ({NUMBER})% and ({NUMBER})% early and its row's T "
           rf"({NUMBER})%, ({NUMBER})%, ({NUMBER})% and\s+({NUMBER})% off, and LIGGGHTS' first slip ({NUMBER})% early, "
           rf"({NUMBER})% late, ({NUMBER})% and ({NUMBER})% early and its\s+row's T ({NUMBER})%, ({NUMBER})%, ({NUMBER})% "
           rf"and ({NUMBER})% off",
           list(-100 * y0.fine_rel) + list(100 * y0.row_T_rel_l2) + [-f0[0], f0[1], -f0[2], -f0[3]]
           + list(100 * lg0.row_T_rel_l2), "the ladder as first made")
    _check(text, rf"LIGGGHTS' robust onset at a\s+quarter of the rate was then ({NUMBER})% late",
           [100 * lg0.robust_rel.iloc[2]], "the old count")
    assert lg0.robust_rel.isna().iloc[-1]  # "at an eighth not reached before theta 0.7"
    (ye,) = by_engine(_csv("dem_rate_ladder_L100_mu0.1_yade_even.csv"))[:1]
    re_ = list(100 * ye.robust_rel)
    _check(text, rf"its first slip comes ({NUMBER})%, ({NUMBER})%, ({NUMBER})% and ({NUMBER})% early, its robust onset "
           rf"({NUMBER})% early,\s+({NUMBER})% late, ({NUMBER})% early and ({NUMBER})% late, and its row's T is ({NUMBER})%, "
           rf"({NUMBER})%, ({NUMBER})% and ({NUMBER})% off",
           list(-100 * ye.fine_rel) + [-re_[0], re_[1], -re_[2], re_[3]] + list(100 * ye.row_T_rel_l2), "even ladder")
    assert (ye.fine_rel.abs() < 0.01).all() and ye.row_T_rel_l2.iloc[2] <= ye.row_T_rel_l2.min() + 0.001


def test_dem_kn_ladder():
    """docs/dem_protocol.md: the pre-onset T field, the onset and the first-slip row's T of each
    engine at each k_n of the ladder (dem_kn_ladder_L100.csv), and the quadrature split of
    LIGGGHTS' field error."""
    text = _doc("docs/dem_protocol.md")
    d = _csv("dem_kn_ladder_L100.csv")
    f, o = d[d.part == "field"], d[d.part == "onset"]

    def col(frame, engine, name, theta=None):
        s = frame[(frame.engine == engine) & ((frame.theta == theta) if theta is not None else True)]
        return list(100 * s.sort_values("kn")[name])

    y2, l2 = col(f, "yade", "T_rel_l2", 2.0), col(f, "liggghts", "T_rel_l2", 2.0)
    assert sorted(f[f.engine == "yade"].kn.unique()) == [1e9, 1e10]  # YADE at 1e8: not settled
    _check(text, rf"is ({NUMBER})% and ({NUMBER})% off for YADE at `1e9` and `1e10`, ({NUMBER})%, ({NUMBER})% and "
           rf"({NUMBER})% for LIGGGHTS", y2 + l2, "pre-onset T at theta 2")
    _check(text, rf"At theta = 1 it is ({NUMBER})% and ({NUMBER})% \(YADE\), ({NUMBER})%, ({NUMBER})% and ({NUMBER})% "
           rf"\(LIGGGHTS\)", col(f, "yade", "T_rel_l2", 1.0) + col(f, "liggghts", "T_rel_l2", 1.0), "theta 1")
    rms = f[f.engine == "yade"].sort_values(["kn", "theta"]).T_rms_diff.to_numpy()
    _check(text, rf"\(YADE: ({NUMBER}) m g at theta 1 and ({NUMBER}) at 2 at `1e9`, ({NUMBER}) at both at `1e10`\)",
           [rms[0], rms[1], rms[2]], "RMS offsets")
    _agrees("0.0113", rms[3], "RMS at 1e10, theta 2")
    _check(text, rf"\(RMS ({NUMBER}) m g at theta 1, ({NUMBER}) at 2\)",
           list(f[(f.engine == "liggghts") & (f.kn == 1e8)].sort_values("theta").T_rms_diff), "LIGGGHTS at 1e8")
    _check(text, rf"is ({NUMBER})% and ({NUMBER})% early for YADE at `1e9` and `1e10`, ({NUMBER})%, ({NUMBER})% and "
           rf"({NUMBER})% early for LIGGGHTS", [-v for v in col(o, "yade", "fine_rel") + col(o, "liggghts", "fine_rel")],
           "onsets")
    _check(text, rf"is off by ({NUMBER})% and ({NUMBER})% \(YADE; the one number that falls with `k_n`\), ({NUMBER})%, "
           rf"({NUMBER})% and ({NUMBER})% \(LIGGGHTS\)", col(o, "yade", "row_T_rel_l2") + col(o, "liggghts", "row_T_rel_l2"),
           "row T")
    _check(text, rf"({NUMBER}) times from `1e9` to `1e8` for LIGGGHTS", [l2[0] / l2[1]], "below")
    _check(text, rf"\(({NUMBER}) to ({NUMBER}) times from `1e9` to `1e10` on both engines",
           [min(y2[1] / y2[0], l2[2] / l2[1]), max(y2[1] / y2[0], l2[2] / l2[1])], "above")
    x = np.array([0.1, 1.0, 10.0])  # k_n / 1e9
    c = np.sqrt(np.linalg.solve(np.column_stack([np.ones(3), 1 / x ** 2, x ** 2]), np.square(l2)))
    _check(text, rf"LIGGGHTS' ({NUMBER})% is ({NUMBER})% nonlinearity, ({NUMBER})% round-off and ({NUMBER})% neither",
           [l2[1], c[1], c[2], c[0]], "quadrature split")
    k = np.logspace(-1, 1, 2001)
    _check(text, rf"no `k_n` gets below about ({NUMBER})%", [np.sqrt(c[0] ** 2 + (c[1] / k) ** 2 + (c[2] * k) ** 2).min()],
           "best k_n")
    assert max(y2 + l2) > 0.5 and min(y2 + l2) > 0.5  # "no k_n of the ladder brings it within 0.5%"


def test_settle_tol_ladder():
    """docs/dem_protocol.md: the settle_tol ladder's pre-onset T errors and YADE's run times
    from dem_settle_ladder_L100.csv."""
    d = _csv("dem_settle_ladder_L100.csv")
    d = d.assign(tol=d["settle_tol"].astype(float), th=d["theta"].astype(float))

    def cell(engine, tol, th, col="T_rel_l2"):
        (v,) = d[(d.engine == engine) & np.isclose(d.tol, tol) & np.isclose(d.th, th)][col]
        return float(v)

    text = _doc("docs/dem_protocol.md")
    _check(text, rf"YADE's pre-onset T field at theta = 2 goes from ({NUMBER})% to ({NUMBER})% off the model at "
           rf"3e-6 \(({NUMBER})% to ({NUMBER})% at theta = 1; RMS difference ({NUMBER}) to ({NUMBER}) m g\)",
           [100 * cell("yade", 1e-5, 2), 100 * cell("yade", 3e-6, 2), 100 * cell("yade", 1e-5, 1),
            100 * cell("yade", 3e-6, 1), cell("yade", 1e-5, 2, "T_rms_diff"), cell("yade", 3e-6, 2, "T_rms_diff")],
           "YADE settle ladder")
    _check(text, rf"\(the run ({NUMBER}) s against ({NUMBER}) s\)",
           [cell("yade", 3e-6, 2, "wall_seconds"), cell("yade", 1e-5, 2, "wall_seconds")], "YADE run times")
    assert cell("liggghts", 3e-6, 2) == cell("liggghts", 1e-5, 2)  # "the same bits"
    _check(text, rf"so 3e-6 gives the same bits \(({NUMBER})%\); at 1e-6 it is ({NUMBER})%",
           [100 * cell("liggghts", 1e-5, 2), 100 * cell("liggghts", 1e-6, 2)], "LIGGGHTS settle ladder")
    assert cell("yade", 3e-6, 2) < 0.005 < cell("liggghts", 1e-6, 2)  # under / above the 0.5% target


def test_settle_tol_ladder_at_fig4s_onset():
    """docs/dem_protocol.md: Fig. 4's onsets at the tighter settling (dem_settle_ladder_L100.csv)
    beside the default's (dem_kn_ladder_L100.csv)."""
    d, kn = _csv("dem_settle_ladder_L100.csv"), _csv("dem_kn_ladder_L100.csv")

    def onset(table, engine, col, tol=None):
        sel = (table.part == "onset") & (table.engine == engine) & np.isclose(table.kn.astype(float), 1e9)
        if tol is not None:
            sel &= np.isclose(table.settle_tol.astype(float), tol)
        (v,) = table[sel][col]
        return 100 * float(v)

    _check(_doc("docs/dem_protocol.md"),
           rf"at 3e-6 YADE's first contact reaches its limit ({NUMBER})% before the model's \(({NUMBER})% at the "
           rf"default, `dem_kn_ladder_L100.csv`\) and its robust onset is ({NUMBER})% late, both within the 1% "
           rf"target; LIGGGHTS at 1e-6 is ({NUMBER})% early \(({NUMBER})% at the default\), its robust onset "
           rf"({NUMBER})% early",
           [-onset(d, "yade", "fine_rel", 3e-6), -onset(kn, "yade", "fine_rel"), onset(d, "yade", "robust_rel", 3e-6),
            -onset(d, "liggghts", "fine_rel", 1e-6), -onset(kn, "liggghts", "fine_rel"),
            -onset(d, "liggghts", "robust_rel", 1e-6)], "settle ladder at Fig. 4's onset")
    assert abs(onset(d, "yade", "fine_rel", 3e-6)) < 1 and abs(onset(d, "yade", "robust_rel", 3e-6)) < 1


def test_what_bounds_fig4s_kernel():
    """README: the roofline of Fig. 4's candidate loop (bench_kernel_roofline.csv): the run's column
    entries and time, the kernel's add rate at the late size and its floor, the fastest rate at any
    size and its floor, BLAS's rate at the late size, and the bound on freezing rows."""
    run, late, best, d = _roofline("bench_kernel_roofline.csv")
    ceil = d[d.part == "ceiling"]
    blas = ceil[ceil.variant.str.startswith("BLAS") & (ceil.candidates == late.candidates)].iloc[0]
    W = run.column_entries
    _check(_doc("README.md"), rf"candidate loop adds ({NUMBER}) entries of response columns \(up to ({NUMBER}) "
           rf"candidates, ({NUMBER}) columns\) and the run took ({NUMBER}) s. The kernel's own add, timed beside it at "
           rf"Fig. 4's late size \(({NUMBER}) candidates, ({NUMBER}) sliding\), does ({NUMBER}) entries per second, so "
           rf"the adds alone take ({NUMBER}) s of it; at the fastest rate it reached at any size \(({NUMBER}) per "
           rf"second, in cache\) they would still take ({NUMBER}) s, over the 60 s target. BLAS's dgemv on the same "
           rf"columns is no ceiling above it \(({NUMBER}) per second at the late size\). The rows of candidates that did "
           rf"not break in their interval carry the rest: leaving them out would gain at most ({NUMBER}) times",
           [W, run.fast_candidates_max, run.fast_response_columns, run.seconds, late.candidates, late.broken,
            late.entries_per_s, W / late.entries_per_s, best, W / best, blas.entries_per_s,
            run.frozen_rows_gain_bound], "roofline")
    assert W / best > 60 and blas.entries_per_s < late.entries_per_s
    assert best == ceil[ceil.variant.str.startswith("kernel.add_columns")].entries_per_s.max()  # the kernel's own


def test_the_paper_scene_on_an_idle_machine():
    """README: the paper scene's kernel alone (bench_kernel_paper_numba.csv): median, least, and how
    far the median is from the 8 s target."""
    row = _csv("bench_kernel_paper_numba.csv").set_index("variant").loc["numba"]
    secs = [float(x) for x in row["seconds"].split(";")]
    assert row["repeats"] == 3 == len(secs) and row["seconds_median"] > 8  # "missed"
    _check(_doc("README.md"), rf"the paper scene's kernel took a median of ({NUMBER}) s of three runs \(({NUMBER}) s "
           rf"least; `benchmarks/results/bench_kernel_paper_numba.csv`\): the 8 s target missed by ({NUMBER})%",
           [row["seconds_median"], min(secs), 100 * (row["seconds_median"] / 8 - 1)], "paper scene alone")


def test_fig4s_scene_on_an_idle_machine():
    """README: Fig. 4's whole range with nothing beside it (bench_kernel_fig4_idle.csv): median,
    least, and the ratio to the 60 s target."""
    row = _csv("bench_kernel_fig4_idle.csv").set_index("variant").loc["numba"]
    secs = [float(x) for x in row["seconds"].split(";")]
    assert row["repeats"] == 3 == len(secs) and row["theta_range"] == "0-20"
    _check(_doc("README.md"), rf"the median was ({NUMBER}) s \(({NUMBER}) s least; "
           rf"`benchmarks/results/bench_kernel_fig4_idle.csv`\), ({NUMBER}) times the target",
           [row["seconds_median"], min(secs), row["seconds_median"] / 60], "Fig. 4 alone")


def test_speed_with_cholmod_side_by_side_with_superlu():
    """README: the kernel with CHOLMOD against SuperLU's, side by side (bench_kernel_L300_cholmod.csv,
    bench_kernel_paper_cholmod.csv): medians, ratios, peak memory, the targets, the bits against the
    NumPy path with CHOLMOD and how far the late state is from SuperLU's."""
    big = _csv("bench_kernel_L300_cholmod.csv").set_index("variant")
    sp, ch = big.loc["numba"], big.loc["numba+cholmod"]
    assert sp["solver"] == "splu" and ch["solver"] == "cholmod" and sp["repeats"] == ch["repeats"] == 3
    text = _doc("README.md")
    _check(text, rf"at L = 300 the kernel took a median of ({NUMBER}) s of three against SuperLU's ({NUMBER}) s "
           rf"\(({NUMBER}) times; peak ({NUMBER}) MB against ({NUMBER}) MB",
           [ch["seconds_median"], sp["seconds_median"], ch["seconds_median"] / sp["seconds_median"], ch["peak_mb_max"],
            sp["peak_mb_max"]], "L = 300 with CHOLMOD")
    assert ch["seconds_median"] <= 120 and ch["peak_mb_max"] < 4096  # "under both the 120 s and the 4 GB targets"
    paper = _csv("bench_kernel_paper_cholmod.csv").set_index("variant")
    sp, ch = paper.loc["numba"], paper.loc["numba+cholmod"]
    _check(text, rf"At the paper scene it took a median of ({NUMBER}) s against SuperLU's ({NUMBER}) s \(({NUMBER}) "
           rf"times\)", [ch["seconds_median"], sp["seconds_median"], ch["seconds_median"] / sp["seconds_median"]],
           "paper scene with CHOLMOD")
    assert ch["seconds_median"] <= 8  # "under the 8 s target"
    same = ["max_rel_diff_Psi", "max_rel_diff_N", "max_rel_diff_T"]
    assert (ch[same] == 0).all() and ch[["onset_identical", "n_slipped_identical", "rollbacks_identical",
                                         "ever_slipped_identical"]].all()
    assert ch["splu_onset_identical"] and ch["onset_theta"] == sp["onset_theta"]
    _check(text, rf"at theta = 20 the paper scene has ({NUMBER}) contacts slipped against ({NUMBER}) and T differs "
           rf"by up to ({NUMBER})% of its largest value", [ch["n_slipped_total"], sp["n_slipped_total"],
                                                          100 * ch["splu_max_rel_diff_T"]], "CHOLMOD against SuperLU")


def test_the_fine_history_window_and_the_onsets_read_with_it():
    """docs/dem_protocol.md's window on Fig. 4's scene is the one the comparison puts there, the
    committed report was made with it (its LIGGGHTS onset is no longer a coarse row), and the
    onsets quoted are the report's."""
    import dem_reference
    from dem_reference.geometry import Geometry
    from dem_reference.protocol import history_fine_around
    from linmodel import Scene

    text = _doc("docs/dem_protocol.md")
    m = _one(text, r"theta (\d\.\d+)-(\d\.\d+) on Fig\. 4's scene", "dem_protocol.md")
    scene = Scene(L=100, mu=0.1)
    p = dem_reference.default_protocol(scene)
    a, b, per = history_fine_around(Geometry(scene, p).model_onset, p)
    assert (float(m[1]), float(m[2])) == (a, b) and p.history_dtheta / per == 0.002
    s = json.loads((ROOT / "docs/results/compare_L100_mu0.1/summary.json").read_text())
    assert all(tuple(s["protocols"][e]["history_fine"]) == (a, b, per) for e in ("yade", "liggghts"))
    rows = pd.read_csv(ROOT / "docs/results/compare_L100_mu0.1/rows.csv").set_index(["pair", "measure"])
    first, robust = "onset theta", "robust onset theta (a tenth of the first slip's row)"
    y, lig = rows.loc[("YADE vs LIGGGHTS", first)], rows.loc[("YADE vs LIGGGHTS", robust)]
    my, mr = rows.loc[("model, rigid walls vs YADE", first)], rows.loc[("model, rigid walls vs YADE", robust)]
    ref = "value_{}_of_reference_run"  # the reference runs' onsets: how the fine rows read one run
    assert abs(float(y[ref.format("b")]) / 0.02 - round(float(y[ref.format("b")]) / 0.02)) > 1e-3  # not a coarse row
    m0, r0 = float(my[ref.format("a")]), float(mr[ref.format("a")])
    vals = [float(y[ref.format(k)]) if i < 2 else float(lig[ref.format(k)]) for i, k in enumerate("baba")]
    _check(text, rf"LIGGGHTS' first contact reaches its limit at theta ({NUMBER}) \(({NUMBER})% of the model's "
           rf"({NUMBER})\) and YADE's at ({NUMBER})\s+\(({NUMBER})%, its wall landing evenly on the rows, below\); their "
           rf"robust onsets come at ({NUMBER}) and\s+({NUMBER}) \(({NUMBER})% and ({NUMBER})% of the model's ({NUMBER})\)",
           [vals[0], 100 * (vals[0] / m0 - 1), m0, vals[1], 100 * (vals[1] / m0 - 1), vals[2], vals[3],
            100 * (vals[2] / r0 - 1), 100 * (vals[3] / r0 - 1), r0], "the onsets read with the fine rows")


def test_the_whole_comparison_of_fig4s_scene_from_an_empty_cache():
    """README: the whole-comparison benchmark (bench_compare_L100_mu0.1.csv): the sessions, the
    model side's runs and seconds one after another, the DEM side's longest engine (YADE, its
    settling a row of its own), their ratio, and the target met."""
    df = _csv("bench_compare_L100_mu0.1.csv")
    runs, tot = df[df["part"] == "run"], df[df["part"] == "total"].set_index("side")
    model, dem = tot.loc["model", "seconds"], tot.loc["dem", "seconds"]
    yade = runs[runs["side"] == "yade"]
    assert np.isclose(model, runs[runs["side"] == "model"]["seconds"].sum(), rtol=1e-5)
    assert np.isclose(dem, max(runs[runs["side"] == s]["seconds"].sum() for s in ("yade", "liggghts")), rtol=1e-5)
    target = df[df["part"] == "target"].iloc[0]
    assert str(target["met"]) == "True" and model < dem
    sessions = int(re.search(r"\((\d+) sessions", target["run"])[1])
    _check(_doc("README.md"), rf"over ({NUMBER}) sessions on this 2-core machine "
           rf"\(`benchmarks/results/bench_compare_L100_mu0\.1\.csv`\): the model side's ({NUMBER}) runs took "
           rf"({NUMBER}) s one after another, the DEM side's longest engine \(YADE: its shared settling and its "
           rf"({NUMBER}) runs, one after another\) ({NUMBER}) s, so the model side took ({NUMBER}) times",
           [sessions, (runs["side"] == "model").sum(), model, len(yade) - 1, dem, model / dem], "bench_compare")
    assert yade["run"].str.contains("settling").sum() == 1 and np.isclose(yade["seconds"].sum(), dem, rtol=1e-5)


def test_how_yades_wall_lands_moves_its_onset():
    """docs/dem_protocol.md and README: YADE's onset with rows every 0.002 and with the
    comparison's rows (yade_landing_L100_mu0.1.csv), the control that changes no bit, and the
    comparison's row being the committed Fig. 4 report's YADE onset."""
    d = _csv("yade_landing_L100_mu0.1.csv")
    one = d[d.yade_damping_elastic == 0.1].set_index("history")
    three = d[d.yade_damping_elastic == 0.3].set_index("history")
    every, comp = one.loc["every 0.002"], one.loc["the comparison's"]
    control = one.loc["every 0.002, to theta 1, a snapshot there"]
    assert control.onset == every.onset and control.robust_onset == every.robust_onset  # "change no bit"
    e3, c3 = three.loc["every 0.002"], three.loc["the comparison's"]
    _check(_doc("docs/dem_protocol.md"), rf"has the first contact's onset ({NUMBER})% before the\s+model's with a row "
           rf"every 0.002 and ({NUMBER})% after it with the comparison's rows \(every 0.02, every\s+0.002 from 0.48\): "
           rf"({NUMBER}) points apart", [-100 * every.onset_rel, 100 * comp.onset_rel, 100 * every.onset_rel_spread],
           "landing, damping 0.1")
    _check(_doc("docs/dem_protocol.md"), rf"the two spacings put it ({NUMBER})% early and ({NUMBER})% late, ({NUMBER})\s+"
           rf"points apart; the robust onset moves with it \(({NUMBER}) and ({NUMBER}) points\)",
           [-100 * e3.onset_rel, 100 * c3.onset_rel, 100 * e3.onset_rel_spread, 100 * every.robust_rel_spread,
            100 * e3.robust_rel_spread], "landing, damping 0.3")
    s = json.loads((ROOT / "docs/results/compare_L100_mu0.1/summary.json").read_text())
    y = {r["measure"]: r for c in s["comparisons"] if (c["a"], c["b"]) == ("model, rigid walls", "YADE")
         for r in c["rows"]}
    # the report's YADE run lands evenly since: its onset is the even landing's row (the test below)
    assert y["onset theta"]["b"] != comp.onset


def test_liggghts_onset_does_not_depend_on_the_history_spacing():
    """docs/dem_protocol.md: LIGGGHTS' onset with a row every 0.002 (the rate ladder at the default
    rate) and with the comparison's rows (the committed Fig. 4 report), and how far apart."""
    d = _csv("dem_rate_ladder_L100_mu0.1.csv")
    every = d[(d.engine == "liggghts") & (d.rate_factor == 1.0)].iloc[0]
    rows = pd.read_csv(ROOT / "docs/results/compare_L100_mu0.1/rows.csv").set_index(["pair", "measure"])
    comp = float(rows.loc[("YADE vs LIGGGHTS", "onset theta"), "value_b_of_reference_run"])
    apart = 100 * abs(every.onset_fine - comp) / every.onset_model
    _check(_doc("docs/dem_protocol.md"), rf"its first contact reaches its\s+limit at ({NUMBER}) with a row every 0.002 "
           rf"\(the rate ladder's run at the default rate\) and at\s+({NUMBER}) with the comparison's rows "
           rf"\(`docs/results/compare_L100_mu0.1`\): ({NUMBER}) points of the\s+model's onset apart",
           [every.onset_fine, comp, apart], "LIGGGHTS spacing")
    landing = _csv("yade_landing_L100_mu0.1.csv")
    assert apart < 100 * landing.onset_rel_spread.min() / 10  # a tenth of YADE's at the least


def test_the_round_off_variants_spread_on_the_default_scene():
    """docs/dem_protocol.md: each engine's u of the late slipped set and total slip on the default
    scene, from its report's rows (the engines' pair: u_a YADE's, u_b LIGGGHTS'), with the
    round-off variant among the runs."""
    s = json.loads((ROOT / "docs/results/compare_L30/summary.json").read_text())
    rows = {r["measure"]: r for c in s["comparisons"] if (c["a"], c["b"]) == ("YADE", "LIGGGHTS") for r in c["rows"]}
    jac, ts = rows["slipped set Jaccard distance, theta=14"], rows["total slip, theta=16"]
    assert len(s["variants"]["YADE"]) == 3 and len(s["variants"]["LIGGGHTS"]) == 2
    _check(_doc("docs/dem_protocol.md"), rf"uncertainty of the slipped set at theta = 14 is ({NUMBER}) \(YADE\) and "
           rf"({NUMBER}) \(LIGGGHTS\) in Jaccard\s+distance, of the total slip at theta = 16 ({NUMBER})% and ({NUMBER})%",
           [jac["u_a"], jac["u_b"], 100 * ts["u_a"], 100 * ts["u_b"]], "round-off spread")


def test_the_even_landing_removes_most_of_the_spacing_dependence():
    """docs/dem_protocol.md: YADE's onset at the two spacings with the even landing (measured as a
    patch before it was the code), its spread against the short last step's, and the patch's run
    with the comparison's rows being the committed Fig. 4 report's YADE run (the same onset to the
    bit: the landing measured is the code's)."""
    even, now = _csv("yade_landing_L100_mu0.1_even.csv"), _csv("yade_landing_L100_mu0.1.csv")
    e1, e3 = (even[even.yade_damping_elastic == d].set_index("history") for d in (0.1, 0.3))
    s = json.loads((ROOT / "docs/results/compare_L100_mu0.1/summary.json").read_text())
    y = {r["measure"]: r for c in s["comparisons"] if (c["a"], c["b"]) == ("model, rigid walls", "YADE")
         for r in c["rows"]}
    assert y["onset theta"]["b_ref"] == e1.loc["the comparison's"].onset
    assert s["driving"]["yade"] == dem_reference.get_engine("yade").driving
    _check(_doc("docs/dem_protocol.md"), rf"the two spacings put the onset ({NUMBER})% and ({NUMBER})% early "
           rf"\(({NUMBER}) points apart\) and, at damping 0.3,\s+({NUMBER})% late and ({NUMBER})% early "
           rf"\(({NUMBER}) points;",
           [-100 * e1.loc["every 0.002"].onset_rel, -100 * e1.loc["the comparison's"].onset_rel,
            100 * e1.onset_rel_spread.iloc[0], 100 * e3.loc["every 0.002"].onset_rel,
            -100 * e3.loc["the comparison's"].onset_rel, 100 * e3.onset_rel_spread.iloc[0]], "even landing")
    _check(_doc("README.md"), rf"a drop of the wall's speed per row that moved Fig. 4's onset by ({NUMBER}) points\s+"
           rf"between rows every 0.002 and the report's \(`benchmarks/results/yade_landing_L100_mu0.1.csv`;\s+"
           rf"({NUMBER}) points landing evenly",
           [100 * now[now.yade_damping_elastic == 0.1].onset_rel_spread.iloc[0], 100 * e1.onset_rel_spread.iloc[0]],
           "README even landing")
    for d in (0.1, 0.3):  # "removes most of it": under half of the committed landing's spread
        assert even[even.yade_damping_elastic == d].onset_rel_spread.max() < \
            0.5 * now[now.yade_damping_elastic == d].onset_rel_spread.max()


def test_liggghts_t_offset_enters_at_the_start_and_a_tighter_settling_removes_it():
    """docs/dem_protocol.md: the early T difference of each engine (dem_settled_offset_L100.csv)
    and LIGGGHTS' rows at 3e-7 and 1e-7 of the settle_tol ladder (dem_settle_ladder_L100.csv):
    the numbers quoted, the offset already there at theta = 0.01, the targets met once settled."""
    o = _csv("dem_settled_offset_L100.csv")

    def early(engine, tol, th, col):
        sel = (o.engine == engine) & np.isclose(o.settle_tol.astype(float), tol) & np.isclose(o.theta.astype(float), th)
        (v,) = o[sel][col]
        return float(v)

    text = _doc("docs/dem_protocol.md")
    _check(text, rf"Settled to the default 1e-5, LIGGGHTS' T differs from the model's by an RMS of ({NUMBER}) m g at "
           rf"theta = 0.01 and ({NUMBER}) at 0.4 \(YADE, settled to 3e-6: ({NUMBER}) and ({NUMBER})\)",
           [early("liggghts", 1e-5, 0.01, "T_rms_diff"), early("liggghts", 1e-5, 0.4, "T_rms_diff"),
            early("yade", 3e-6, 0.01, "T_rms_diff"), early("yade", 3e-6, 0.4, "T_rms_diff")], "early offset")
    _check(text, rf"there at the first snapshot, ({NUMBER}) times the model's own T there \(YADE: ({NUMBER})\), and it "
           rf"is the field of theta = 0.4 \(cosine ({NUMBER}); YADE ({NUMBER})\)",
           [early("liggghts", 1e-5, 0.01, "T_rel_l2"), early("yade", 3e-6, 0.01, "T_rel_l2"),
            early("liggghts", 1e-5, 0.01, "cosine_to_last"), early("yade", 3e-6, 0.01, "cosine_to_last")], "early field")
    _check(text, rf"Settled to 1e-7, LIGGGHTS' RMS difference is ({NUMBER}) m g at theta = 0.01 and ({NUMBER}) at 0.4 "
           rf"\(relative L2 at 0.4: ({NUMBER})% to ({NUMBER})%\), and what is left is another field \(cosine ({NUMBER})",
           [early("liggghts", 1e-7, 0.01, "T_rms_diff"), early("liggghts", 1e-7, 0.4, "T_rms_diff"),
            100 * early("liggghts", 1e-5, 0.4, "T_rel_l2"), 100 * early("liggghts", 1e-7, 0.4, "T_rel_l2"),
            early("liggghts", 1e-7, 0.01, "cosine_to_last")], "settled to 1e-7")
    # the offset does not grow with theta: it is largest at the first snapshot, on both engines
    for engine, tol in (("liggghts", 1e-5), ("yade", 3e-6)):
        rms = [early(engine, tol, th, "T_rms_diff") for th in (0.01, 0.03, 0.1, 0.4)]
        assert rms == sorted(rms, reverse=True), engine

    d = _csv("dem_settle_ladder_L100.csv")
    d = d[d.engine == "liggghts"].assign(tol=d["settle_tol"].astype(float))

    def lad(part, tol, col, th=None):
        sel = (d.part == part) & np.isclose(d.tol, tol)
        if th is not None:
            sel &= np.isclose(d["theta"].astype(float), th)
        (v,) = d[sel][col]
        return float(v)

    _check(text, rf"the pre-onset T at theta = 2 \(mu = 0.5\) is ({NUMBER})% and ({NUMBER})% off the model \(({NUMBER})% "
           rf"at the default, ({NUMBER})% at 1e-6\), within the 0.5% target; Fig. 4's first contact reaches its limit "
           rf"({NUMBER})% and ({NUMBER})% before the model's \(({NUMBER})% at the default\), the robust onset is "
           rf"({NUMBER})% and ({NUMBER})% early",
           [100 * lad("field", 3e-7, "T_rel_l2", 2), 100 * lad("field", 1e-7, "T_rel_l2", 2),
            100 * lad("field", 1e-5, "T_rel_l2", 2), 100 * lad("field", 1e-6, "T_rel_l2", 2),
            -100 * lad("onset", 3e-7, "fine_rel"), -100 * lad("onset", 1e-7, "fine_rel"),
            -100 * float(_csv("dem_kn_ladder_L100.csv").query("part == 'onset' and engine == 'liggghts' and kn == 1e9")
                         .fine_rel.iloc[0]),
            -100 * lad("onset", 3e-7, "robust_rel"), -100 * lad("onset", 1e-7, "robust_rel")], "LIGGGHTS settled")
    assert lad("field", 1e-7, "T_rel_l2", 2) < 0.005 < lad("field", 1e-6, "T_rel_l2", 2)
    assert abs(lad("onset", 1e-7, "fine_rel")) < 0.01 and abs(lad("onset", 1e-7, "robust_rel")) < 0.01


def test_the_default_scenes_reference_runs_are_the_farthest_of_their_sides():
    """README: at theta = 14 the model's slipped set against every cached run of both engines
    (late_state_runs_L30.csv: YADE's runs of two drivings, LIGGGHTS' three), each engine's
    reference run the farthest; the CSV's reference runs are the committed report's (the same
    distance to the model as the report's reference-run E)."""
    d = _csv("late_state_runs_L30.csv")
    m = d[(d.theta == 14) & (d.run_a == "model, rigid walls")].set_index("run_b").jaccard_distance
    yade, lig = m[m.index.str.startswith("YADE")], m[m.index.str.startswith("LIGGGHTS")]
    assert len(yade) == 7 and len(lig) == 3 and yade.idxmax() == "YADE" and lig.idxmax() == "LIGGGHTS"
    s = json.loads((ROOT / "docs/results/compare_L30/summary.json").read_text())
    rows = {(c["a"], c["b"]): r for c in s["comparisons"] for r in c["rows"]
            if r["measure"] == "slipped set Jaccard distance, theta=14"}
    assert np.isclose(rows[("model, rigid walls", "YADE")]["diff_ref"], yade["YADE"], rtol=1e-12)
    assert np.isclose(rows[("model, rigid walls", "LIGGGHTS")]["diff_ref"], lig["LIGGGHTS"], rtol=1e-12)
    _check(_doc("README.md"), rf"at theta = 14 the model's slipped set lies ({NUMBER})-({NUMBER}) from YADE's\s+"
           rf"seven runs of two drivings of the wall and ({NUMBER})-({NUMBER}) from LIGGGHTS' three",
           [yade.min(), yade.max(), lig.min(), lig.max()], "late state runs")
