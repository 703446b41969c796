"""The README states what the committed reports say, and stands alone."""
import json
import re
from pathlib import Path

from comparisons.report import README_BEGIN, README_END, summary_label, verdict_markdown

ROOT = Path(__file__).resolve().parent.parent


def _committed_summaries():
    out = {}
    for f in sorted((ROOT / "docs" / "results").glob("compare_*/summary.json")):
        s = json.loads(f.read_text())
        out[summary_label(s)] = s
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
