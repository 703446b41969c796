"""The paper's own scenes (L = 100; Fig. 3: mu = 0.5, Fig. 4: mu = 0.1) against YADE and LIGGGHTS:
the committed results in docs/results/ and a rerun of them (``make validate-paper``, by hand; cached
DEM runs and model ensembles in ``PAPER_CACHE`` are reused, uncached it is about an hour on two
cores). Every asserted row of every pair passes, or fails with a measured reason the report gives
(``comparisons.report.KNOWN_REASONS``); a failure nobody has explained fails the test."""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from linmodel import Scene

pytestmark = [pytest.mark.paper, pytest.mark.dem]

ROOT = Path(__file__).resolve().parent.parent
# the make target's settings (Makefile: paper-results)
SCENES = {"compare_L100_mu0.5": dict(mu=0.5, ensemble=0), "compare_L100_mu0.1": dict(mu=0.1, ensemble=4)}


def unexplained_failures(summary):
    """Asserted rows that fail in any pair without a measured reason; every pair is checked to
    have asserted its measures (a pair that asserted nothing would pass vacuously)."""
    from comparisons.report import reason_for

    pairs = {(c["a"], c["b"]) for c in summary["comparisons"]}
    for eng in ("YADE", "LIGGGHTS"):
        assert {("model, rigid walls", eng), ("model, k_w = 100", eng)} <= pairs, pairs
    assert ("YADE", "LIGGGHTS") in pairs, pairs
    bad = []
    for c in summary["comparisons"]:
        assert c["asserted"] >= 50, (c["a"], c["b"], c["asserted"])
        pair = " vs ".join("model" if n.startswith("model") else n.lower() for n in (c["a"], c["b"]))
        bad += [(c["a"], c["b"], r["measure"], r["diff"], r["tolerance"]) for r in c["rows"]
                if r["ok"] is False and reason_for(pair, summary["scene"]["L"], summary["scene"]["mu"], r["measure"]) is None]
    return bad


@pytest.mark.parametrize("name", sorted(SCENES))
def test_committed_result_passes(name):
    s = json.loads((ROOT / "docs" / "results" / name / "summary.json").read_text())
    assert s["scene"]["L"] == 100 and s["scene"]["mu"] == SCENES[name]["mu"]
    assert not unexplained_failures(s)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_rerun_passes(name, tmp_path):
    from comparisons.driver import run_compare

    cfg = SCENES[name]
    s = run_compare(Scene(L=100, mu=cfg["mu"]), engines=("yade", "liggghts"), theta_end=20.0, out=tmp_path / name,
                    cache=os.environ.get("PAPER_CACHE", ROOT / ".cache" / "dem"), progress=False,
                    ensemble=cfg["ensemble"])
    assert not unexplained_failures(s)
