"""The README states what the committed reports say, and stands alone."""
import json
import re
from pathlib import Path

from comparisons.report import README_BEGIN, README_END, folder_label, verdict_markdown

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
    assert block == verdict_markdown(_committed_summaries()).strip(), "run `make verdicts`"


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


def test_readme_summary_of_the_verdicts_is_the_committed_reports():
    """The sentences under the verdict table: all pass at L = 30, mu = 0.5 and on Fig. 3's scene;
    on Fig. 4's only the onset and the late zone angles fail; the sweep's failing frictions are
    exactly those its results.csv fails at."""
    import pandas as pd

    text = " ".join((ROOT / "README.md").read_text().split())
    assert "every asserted measure passes on every pair at L = 30, mu = 0.5 and on Fig. 3's scene" in text
    assert "Fig. 4's scene (mu = 0.1) fails its onset and late zone angles" in text
    results = ROOT / "docs" / "results"
    vv20 = json.loads((ROOT / "docs" / "results" / "compare_L30_yade" / "summary.json").read_text())
    counts = {(c["passed"], c["failed"], c["undetermined"], c["asserted"]) for c in vv20["comparisons"]}
    (p, f, u, n), = counts  # every pair the same
    assert (f"Each of its pairs has {p} measures passing, {f} failing and {u} not determined of {n}: the robust "
            "onset") in text
    undetermined = {r["measure"] for c in vv20["comparisons"] for r in c["rows"] if r["status"] == "not determined"}
    assert undetermined == {"robust onset theta (a tenth of the first slip's row)"}, undetermined
    for name in ("compare_L30", "compare_L100_mu0.5"):
        assert not _failing_measures(json.loads((results / name / "summary.json").read_text())), name
    fails = _failing_measures(json.loads((results / "compare_L100_mu0.1" / "summary.json").read_text()))
    assert "onset theta" in fails and any("zone angle" in m for m in fails)
    assert all(m == "onset theta" or "zone angle" in m for m in fails), fails
    sweep = pd.read_csv(results / "sweep_mu" / "results.csv")
    asserted = sweep[sweep["pass"].notna() & (sweep["tolerance"] != "model")]
    failing = sorted({float(m) for m in asserted[asserted["pass"].astype(str) != "True"]["mu"]})
    quoted = re.search(r"fails late measures at mu = ([0-9., and]+?)\. ", text).group(1)
    assert [float(x) for x in re.findall(r"[0-9.]+", quoted)] == failing, (quoted, failing)
