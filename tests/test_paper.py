"""The paper's own scenes (L = 100; Fig. 3: mu = 0.5, Fig. 4: mu = 0.1) against YADE and LIGGGHTS,
and L = 100 at the other frictions against YADE: the committed results in docs/results/ and a rerun of them (``make validate-paper``, by hand;
cached runs in ``PAPER_CACHE`` are reused). Every asserted row of every pair is decided by the
rule of ``comparisons.compare`` with each side's uncertainty measured from its variants; a row
that fails is a finding and must be named in the README's findings, and the rerun must give the
committed verdicts. A measured explanation never makes a failing row pass."""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from linmodel import Scene

pytestmark = [pytest.mark.paper, pytest.mark.dem]

ROOT = Path(__file__).resolve().parent.parent
# folder: (mu, engines)
SCENES = {"compare_L100_mu0.5": (0.5, ("yade", "liggghts")), "compare_L100_mu0.1": (0.1, ("yade", "liggghts")),
          "compare_L100_mu0.3": (0.3, ("yade",)), "compare_L100_mu1.0": (1.0, ("yade",))}
TITLES = {"yade": "YADE", "liggghts": "LIGGGHTS"}
STATUSES = {"pass", "fail", "not determined"}


def _check(summary, engines):
    pairs = {(c["a"], c["b"]) for c in summary["comparisons"]}
    for eng in (TITLES[e] for e in engines):
        assert {("model, rigid walls", eng), ("model, k_w = 100", eng)} <= pairs, pairs
        assert summary["variants"][eng], f"{eng}'s uncertainty was not measured"
    assert summary["variants"]["model, rigid walls"], "the model's uncertainty was not measured"
    readme = " ".join((ROOT / "README.md").read_text().split())
    for c in summary["comparisons"]:
        assert c["asserted"] >= 50, (c["a"], c["b"], c["asserted"])
        for r in c["rows"]:
            assert r["status"] in STATUSES | {"reported"}, r
            if r["status"] == "fail" and c["a"].startswith("model"):
                assert r["measure"] in readme, f"a finding the README does not name: {c['a']} vs {c['b']}: {r}"


@pytest.mark.parametrize("name", sorted(SCENES))
def test_committed_result_decides_every_row_and_names_its_findings(name):
    s = json.loads((ROOT / "docs" / "results" / name / "summary.json").read_text())
    mu, engines = SCENES[name]
    assert s["scene"]["L"] == 100 and s["scene"]["mu"] == mu and sorted(s["engines"]) == sorted(engines)
    _check(s, engines)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_rerun_gives_the_committed_verdicts(name, tmp_path):
    from comparisons.driver import run_compare

    mu, engines = SCENES[name]
    s = run_compare(Scene(L=100, mu=mu), engines=engines, theta_end=20.0,
                    out=tmp_path / name, cache=os.environ.get("PAPER_CACHE", ROOT / ".cache" / "dem"), progress=False)
    _check(s, engines)
    committed = json.loads((ROOT / "docs" / "results" / name / "summary.json").read_text())
    counts = lambda x: {(c["a"], c["b"]): (c["passed"], c["failed"], c["undetermined"]) for c in x["comparisons"]}  # noqa: E731
    assert counts(s) == counts(committed)
