"""The README states what the committed reports say, and stands alone."""
import json
import re
from pathlib import Path

import dem_reference
from comparisons.report import README_BEGIN, README_END, folder_label, readme_block
from dem_reference.protocol import liggghts_settle_tol, settle_tol_for

ROOT = Path(__file__).resolve().parent.parent


def _committed_summaries():
    """Every committed comparison, single ones and a sweep's scenes, in `make verdicts`' order."""
    out = {}
    res = ROOT / "docs" / "results"
    for f in sorted([*res.glob("compare_*/summary.json"), *res.glob("*/scenes/*/summary.json")],
                    key=lambda f: str(f.parent.relative_to(ROOT))):
        s = json.loads(f.read_text())
        out[folder_label(f.parent, s)] = s
    return out


def test_readme_verdict_table_is_the_committed_reports():
    text = (ROOT / "README.md").read_text()
    block = text[text.index(README_BEGIN) + len(README_BEGIN): text.index(README_END)].strip()
    assert block == readme_block(_committed_summaries()).strip(), "run `make verdicts`"


def test_readme_and_code_point_at_nothing_outside_the_repository():
    for path in [ROOT / "README.md", *ROOT.glob("docs/*.md"), *ROOT.glob("linmodel/*.py"),
                 *ROOT.glob("dem_reference/**/*.py"), *ROOT.glob("comparisons/*.py")]:
        assert "shared/" not in path.read_text(), path


def test_readme_links_resolve():
    text = (ROOT / "README.md").read_text()
    for target in re.findall(r"\]\(([^)#]+)\)", text):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), target


def _failing_measures(summary):
    return {r["measure"] for c in summary["comparisons"] for r in c["rows"] if r["ok"] is False}


def _vv20_rows(status, L=(10, 30)):
    """(mu, pair, measure, row) of every row with ``status`` in the committed V&V 20 reports of the
    sizes ``L`` (the paper's L = 100 scenes have findings of their own)."""
    out = []
    for s in _committed_summaries().values():
        if s["scene"]["L"] not in L:
            continue
        for c in s["comparisons"]:
            if "undetermined" in c:
                out += [(s["scene"]["mu"], f"{c['a']} vs {c['b']}", r["measure"], r) for r in c["rows"]
                        if r.get("status") == status]
    return out


def _kind(measure):
    return re.sub(r"(, theta.*| to eta, window.*| theta \(a tenth.*)$", "", measure)


def test_readme_findings_are_the_failing_rows_of_the_v_and_v_20_reports():
    """The first lines of the verdict section: the frictions at which the model agrees with YADE
    on everything, and each failing row named by engine, friction and measure, with the sizes
    quoted; nothing fails that the text leaves out."""
    text = " ".join((ROOT / "README.md").read_text().split())
    fails = _vv20_rows("fail")
    yade_clean = sorted({mu for s in _committed_summaries().values() for mu in [s["scene"]["mu"]]
                         if s["scene"]["L"] == 30 and any("undetermined" in c for c in s["comparisons"])}
                        - {mu for mu, pair, _, _ in fails if pair.endswith("vs YADE")})
    assert yade_clean == [0.1, 0.2, 0.3, 0.5, 0.7, 1.0]
    assert "no row fails against YADE for mu = 0.1, 0.2, 0.3, 0.5, 0.7 and 1" in text
    nd_yade = [r for mu, pair, m, r in _vv20_rows("not determined") if pair.endswith("vs YADE")]
    assert {(mu, m) for mu, pair, m, _ in _vv20_rows("not determined") if pair.endswith("vs YADE")} == {
        (0.7, "total slip, theta=16")}
    r = nd_yade[0]
    assert (f"only the total slip at theta = 16 at mu = 0.7 is not determined (the two sides' variants spread it by "
            f"u = {100 * r['u']:.1f}%, the model's own by {100 * r['u_a']:.1f}%, against a {100 * r['target']:g}% "
            f"target)") in text
    # every failing row, as the text names it: (engine side, mu, kind of measure)
    named = {("LIGGGHTS", 0.7, "total slip"), ("LIGGGHTS", 1.0, "total slip")}
    found = {(pair.split(" vs ")[1], mu, _kind(m)) for mu, pair, m, _ in fails}
    assert found == named, found ^ named

    def size(mu, pair, measure):
        (r,) = [r for m_, p, m, r in fails if m_ == mu and p == pair and m == measure]
        assert r["diff"] > 0  # "more than"
        return f"{100 * abs(r['diff']):.1f}%"

    lig = "model, rigid walls vs LIGGGHTS"
    assert {(mu, m) for mu, pair, m, _ in fails if pair == lig} == {
        (0.7, "total slip, theta=3"), (1.0, "total slip, theta=4"), (1.0, "total slip, theta=16")}
    assert (f"at mu = 0.7 at theta = 3 ({size(0.7, lig, 'total slip, theta=3')} more than the model's, against a 5% "
            f"target) and at mu = 1 at theta = 4 ({size(1.0, lig, 'total slip, theta=4')} more) and theta = 16 "
            f"({size(1.0, lig, 'total slip, theta=16')} more)") in text
    assert {(mu, m) for mu, pair, m, _ in fails if pair == "YADE vs LIGGGHTS"} == {
        (0.7, "total slip, theta=3"), (1.0, "total slip, theta=16")}
    assert (f"the total slip at theta = 3 at mu = 0.7, {size(0.7, 'YADE vs LIGGGHTS', 'total slip, theta=3')}, and "
            f"at theta = 16 at mu = 1, {size(1.0, 'YADE vs LIGGGHTS', 'total slip, theta=16')}") in text
    # at L = 30 LIGGGHTS against YADE fails where LIGGGHTS against the model does
    lig = {(mu, _kind(m)) for mu, pair, m, _ in fails if pair.startswith("model") and pair.endswith("LIGGGHTS")}
    assert {(mu, _kind(m)) for mu, pair, m, _ in fails if pair == "YADE vs LIGGGHTS"} == lig
    # on Fig. 4's scene LIGGGHTS' first contact fails against the model, not against YADE
    fig4 = json.loads((ROOT / "docs" / "results" / "compare_L100_mu0.1" / "summary.json").read_text())
    first = {(c["a"], c["b"]): r for c in fig4["comparisons"] for r in c["rows"] if r["measure"] == "onset theta"}
    lo, e = first[("model, rigid walls", "LIGGGHTS")], first[("YADE", "LIGGGHTS")]
    assert lo["status"] == "fail" and e["status"] == "pass" and lo["diff"] < 0 and e["diff"] < 0
    assert (f"its first contact's onset: over its three runs {-100 * lo['diff']:.2f}% before the model's, against a "
            f"{100 * lo['target']:g}% target that its variants' 2u = {200 * lo['u']:.2f}% do not widen; its reference "
            f"run alone is {-100 * lo['diff_ref']:.2f}% early; its robust onset agrees") in text
    assert len(fig4["variants"]["LIGGGHTS"]) == 2  # "its three runs"
    assert f"LIGGGHTS' first contact's onset is {-100 * e['diff']:.2f}% from YADE's, which passes" in text


def test_the_default_scene_passes_every_row_and_says_what_the_reference_runs_alone_gave():
    """The default scene (L = 30, mu = 0.5) passes every asserted row on every pair; the README
    quotes its late rows by E over every run and by the reference runs' E alone (which failed),
    and that YADE's reference run is the farthest of its runs from the model (measured here from
    the distances the report's rows hold: the reference run's distance to the model against the
    mean over every pair)."""
    text = " ".join((ROOT / "README.md").read_text().split())
    default = json.loads((ROOT / "docs" / "results" / "compare_L30" / "summary.json").read_text())
    assert all(c["failed"] == 0 and c["undetermined"] == 0 and c["passed"] == c["asserted"]
               for c in default["comparisons"])
    row = {(c["a"], c["b"], r["measure"]): r for c in default["comparisons"] for r in c["rows"]}
    jac = "slipped set Jaccard distance, theta=14"
    yr, lr = row[("model, rigid walls", "YADE", jac)], row[("model, rigid walls", "LIGGGHTS", jac)]
    ts = row[("model, rigid walls", "YADE", "total slip, theta=16")]
    # failed by the reference runs' E: beyond the target, which 2u does not widen
    assert all(r["diff_ref"] > max(r["target"], 2 * r["u"]) for r in (yr, lr))
    assert yr["diff"] < yr["diff_ref"] and lr["diff"] < lr["diff_ref"]  # the reference runs lie farther
    assert (f"its slipped set at theta = 14 fails against both engines (a Jaccard distance of {yr['diff_ref']:.3f} "
            f"from YADE's reference run and {lr['diff_ref']:.3f} from LIGGGHTS', against a {yr['target']:g} target); "
            f"over every run the distances are {yr['diff']:.3f} and {lr['diff']:.3f}. The rigid-wall model's total "
            f"slip at theta = 16 is {100 * ts['diff_ref']:.1f}% below YADE's reference run and {100 * ts['diff']:.1f}% "
            f"below YADE's mean.") in text
    for engine in ("YADE", "LIGGGHTS"):  # the round-off variant is among the runs
        assert any("disks started off their sites" in v for v in default["variants"][engine]), engine


def test_readme_lists_every_kind_of_not_determined_row():
    text = " ".join((ROOT / "README.md").read_text().split())
    nd = {(mu, _kind(m), "LIGGGHTS" in pair) for mu, pair, m, _ in _vv20_rows("not determined")}
    named = {(0.7, "total slip", False), (0.7, "total slip", True), (0.1, "robust onset", True),
             (0.7, "wall torque", True), (0.7, "zone angle", True), (1.0, "zone angle", True)}
    assert nd == named, nd ^ named
    (u,) = {round(r["u"], 3) for mu, pair, m, r in _vv20_rows("not determined") if mu == 0.1}
    assert (f"the total slip at theta = 16 at mu = 0.7 (on every pair), LIGGGHTS' robust onset at mu = 0.1 "
            f"(u = {100 * u:.1f}%, against the model and YADE), its wall torque and a late zone angle at mu = 0.7, and "
            "a late zone angle between the engines at mu = 1.") in text
    assert {m for mu, pair, m, _ in _vv20_rows("not determined") if mu == 0.7 and pair.endswith("vs YADE")} == {
        "total slip, theta=16"}
    assert {pair for mu, pair, m, _ in _vv20_rows("not determined") if mu == 1.0} == {"YADE vs LIGGGHTS"}


def test_every_committed_report_is_decided_by_vv20_and_the_default_scene_passes_between_the_engines():
    """Every committed report, the paper's two scenes among them, is decided by V&V 20 with each
    side's variants, YADE settled to settle_tol_for(L = 100); the default scene passes every
    asserted row on every pair."""
    text = " ".join((ROOT / "README.md").read_text().split())
    results = ROOT / "docs" / "results"
    for name in ("compare_L100_mu0.5", "compare_L100_mu0.1"):
        s = json.loads((results / name / "summary.json").read_text())
        assert all("undetermined" in c for c in s["comparisons"]) and s["variants"]["YADE"], name
        assert s["variants"]["LIGGGHTS"] and s["protocols"]["yade"]["settle_tol"] == 3e-6, name
    assert "fixed tolerances" not in text.split("<!-- verdicts")[1].split("<!-- /verdicts -->")[0]
    default = json.loads((results / "compare_L30" / "summary.json").read_text())
    assert all("undetermined" in c for c in default["comparisons"])
    assert all(c["passed"] == c["asserted"] for c in default["comparisons"])
    assert ("The default scene (L = 30, mu = 0.5, `make compare`, here with both engines) passes every asserted "
            "measure on every pair (above).") in text


def test_readme_says_fig3s_verdict_as_its_report_has_it():
    """Fig. 3's scene (L = 100, mu = 0.5), made with today's protocol (LIGGGHTS settled to 1e-7,
    fine rows around the onset, E of every run): every asserted row passes on every pair, and the
    README's first lines and its Fig. 3 bullet quote the onsets, the pre-onset T and the slipped
    set at theta = 14 by the sizes its report has."""
    text = " ".join((ROOT / "README.md").read_text().split())
    s = json.loads((ROOT / "docs" / "results" / "compare_L100_mu0.5" / "summary.json").read_text())
    assert s["protocols"]["liggghts"]["settle_tol"] == 1e-7
    assert all(p.get("history_fine") is not None for p in s["protocols"].values())
    by_pair = {(c["a"], c["b"]): c for c in s["comparisons"]}
    assert len(by_pair) == 5
    assert all(c["passed"] == c["asserted"] and c["failed"] == 0 and c["undetermined"] == 0 for c in by_pair.values())
    assert all(r["status"] == "pass" for c in by_pair.values() for r in c["rows"] if r["status"] != "reported")
    (n,) = {c["asserted"] for c in by_pair.values()}
    assert (f"on the paper's Fig. 3 scene (L = 100, mu = 0.5: {n} of {n} on both wall variants, against "
            "either engine)") in text

    def row(a, b, measure):
        (r,) = [r for r in by_pair[(a, b)]["rows"] if r["measure"] == measure]
        return r

    def pct(x):
        return f"{100 * abs(x):.2f}%"

    def when(x):
        return "before" if x < 0 else "after"

    robust = "robust onset theta (a tenth of the first slip's row)"
    model = "model, rigid walls"
    y1, l1 = row(model, "YADE", "onset theta")["diff"], row(model, "LIGGGHTS", "onset theta")["diff"]
    y2, l2 = row(model, "YADE", robust)["diff"], row(model, "LIGGGHTS", robust)["diff"]
    assert (f"Over their runs YADE's first contact reaches its limit {pct(y1)} {when(y1)} the model's and "
            f"LIGGGHTS' {pct(l1)} {when(l1)} it; their robust onsets come {pct(y2)} {when(y2)} and "
            f"{pct(l2)} {when(l2)} it.") in text
    el = row("YADE", "LIGGGHTS", robust)["diff"]
    assert (f"LIGGGHTS' robust onset, which failed when its runs settled to 1e-5 and were decided by the "
            f"reference runs' E (3.5% after the model's), now comes {pct(l2)} {when(l2)} the model's and "
            f"{pct(el)} {when(el)} YADE's") in text
    pre = "pre-onset T at theta=2 (rel. L2)"
    ty, tl, te = (row(model, "YADE", pre), row(model, "LIGGGHTS", pre), row("YADE", "LIGGGHTS", pre))
    assert len({ty["target"], tl["target"], te["target"]}) == 1
    assert (f"The pre-onset T field at theta = 2 lies {pct(ty['diff'])} from the model's for YADE (its reference "
            f"run against the rigid-wall model's, {pct(ty['diff_ref'])}) and {pct(tl['diff'])} for LIGGGHTS "
            f"({pct(tl['diff_ref'])}), against the report's {100 * ty['target']:g}% target; between the engines "
            f"{pct(te['diff'])}.") in text
    jac = row("YADE", "LIGGGHTS", "slipped set Jaccard distance, theta=14")
    assert jac["status"] == "pass" and jac["diff"] <= jac["target"]
    assert (f"At Fig. 3's scene every row is decided: the slipped set at theta = 14 between the engines, not "
            f"determined when it was decided by the reference runs alone, lies {jac['diff']:.3f} apart over every "
            f"run, against a {jac['target']:g} target.") in text


def _yade_scene_at_L100(folder, mu):
    """(README text, {pair: comparison}) of a committed L = 100 scene against YADE alone, checked to
    be that scene, decided by V&V 20 with YADE's variants and settled as the paper scenes are."""
    text = " ".join((ROOT / "README.md").read_text().split())
    s = json.loads((ROOT / "docs" / "results" / folder / "summary.json").read_text())
    assert s["scene"]["L"] == 100 and s["scene"]["mu"] == mu and s["variants"]["YADE"]
    assert s["protocols"]["yade"]["settle_tol"] == 3e-6
    pairs = {(c["a"], c["b"]): c for c in s["comparisons"]}
    assert set(pairs) == {("model, rigid walls", "YADE"), ("model, k_w = 100", "YADE")}
    assert all("undetermined" in c for c in pairs.values())
    return text, pairs


def test_readme_says_the_L100_mu03_verdict_as_its_report_has_it():
    """L = 100, mu = 0.3 (YADE, as issue 26 asks): every asserted measure passes on both wall
    variants, by the counts its report has, and the README's first lines say so."""
    text, pairs = _yade_scene_at_L100("compare_L100_mu0.3", 0.3)
    assert all(c["passed"] == c["asserted"] for c in pairs.values())
    (n,) = {c["asserted"] for c in pairs.values()}
    assert f"at L = 100, mu = 0.3 (YADE only: {n} of {n} on both wall variants)" in text


def test_readme_says_the_L100_mu1_verdict_as_its_report_has_it():
    """L = 100, mu = 1 (YADE, as issue 26 asks): no row fails on either wall variant, and the one
    row not determined is the total slip at theta = 16, by each side's spread its report has."""
    text, pairs = _yade_scene_at_L100("compare_L100_mu1.0", 1.0)
    assert all(c["failed"] == 0 for c in pairs.values())
    (counts,) = {(c["passed"], c["asserted"]) for c in pairs.values()}
    nd = [r for c in pairs.values() for r in c["rows"] if r["status"] == "not determined"]
    assert {r["measure"] for r in nd} == {"total slip, theta=16"} and len(nd) == 2
    assert {r["target"] for r in nd} == {0.05} and all(r["u"] > r["target"] for r in nd)
    (u_model,) = {f"{100 * r['u_a']:.1f}%" for r in nd}
    (u_yade,) = {f"{100 * r['u_b']:.1f}%" for r in nd}
    assert (f"At L = 100, mu = 1 (YADE only) no row fails on either wall variant: {counts[0]} of {counts[1]} "
            f"pass and the total slip at theta = 16 is not determined (the model's own variants spread it by "
            f"u = {u_model}, YADE's by {u_yade}, against a 5% target)") in text


def test_readme_says_fig4s_verdict_as_its_report_has_it():
    """The first lines on Fig. 4's scene (L = 100, mu = 0.1): every asserted measure passes against
    YADE and between the engines; against LIGGGHTS the one failing row is its first contact's
    onset (the bullet of its own above), every variant (the round-off one among them) deciding."""
    text = " ".join((ROOT / "README.md").read_text().split())
    s = json.loads((ROOT / "docs" / "results" / "compare_L100_mu0.1" / "summary.json").read_text())
    by_pair = {(c["a"], c["b"]): c for c in s["comparisons"]}
    assert len(by_pair) == 5 and all(c["undetermined"] == 0 for c in by_pair.values())
    yade = [by_pair[(m, "YADE")] for m in ("model, rigid walls", "model, k_w = 100")]
    assert all(c["passed"] == c["asserted"] for c in yade + [by_pair[("YADE", "LIGGGHTS")]])
    n = {c["asserted"] for c in yade}
    assert len(n) == 1 and f"on the paper's Fig. 4 scene (L = 100, mu = 0.1: {n.pop()} of" in text
    fails = {(a, b, r["measure"]) for (a, b), c in by_pair.items() for r in c["rows"] if r["status"] == "fail"}
    assert fails == {(m, "LIGGGHTS", "onset theta") for m in ("model, rigid walls", "model, k_w = 100")}


def test_every_committed_report_is_made_with_todays_protocol():
    """Each engine settles to the tolerance its rule gives for the scene's size (settle_tol_for,
    liggghts_settle_tol), every comparison reads its history finely around the onset, YADE's
    wall lands evenly on the rows, each engine has its round-off variant and every row is decided
    by the E of every run: every committed report (sweep scenes included) is made so, and the
    README says it and names none as made before."""
    text = " ".join((ROOT / "README.md").read_text().split())
    results = ROOT / "docs" / "results"
    summaries = sorted(results.glob("*/summary.json")) + sorted(results.glob("*/scenes/*/summary.json"))
    assert len(summaries) >= 10
    yade_driving = dem_reference.get_engine("yade").driving
    settle_rule = {"yade": settle_tol_for, "liggghts": liggghts_settle_tol}
    for f in summaries:
        s = json.loads(f.read_text())
        for name, p in s["protocols"].items():
            assert p["settle_tol"] == settle_rule[name](s["scene"]["L"]), (f, name)
        assert all(p.get("history_fine") is not None for p in s["protocols"].values()), f
        if "yade" in s["protocols"]:
            assert s.get("driving", {}).get("yade") == yade_driving, f
        engines = [e for e in ("YADE", "LIGGGHTS") if e.lower() in s["protocols"]]
        assert engines, f
        for e in engines:
            assert any("disks started off their sites" in v for v in s["variants"].get(e, [])), (f, e)
        assert all("diff_ref" in r for c in s["comparisons"] for r in c["rows"]), f
    assert "to be made again" not in text and "were made before" not in text and "was made before" not in text
    assert ("Every committed report, L = 100 at mu = 0.3 and 1 among them, is made with today's protocol: its "
            "history read every 0.002 around the onset (`Protocol.history_fine`), YADE's wall landing evenly on "
            "the rows, each engine's round-off variant among its runs, and every row decided by the E of every "
            "run.") in text
