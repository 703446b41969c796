"""The paper's own scenes (L = 100; Fig. 3: mu = 0.5, Fig. 4: mu = 0.1) against YADE: the
committed results in docs/results/ and a rerun of them (``make validate-paper``, by hand; cached
DEM runs and model ensembles in ``PAPER_CACHE`` are reused, uncached it is about an hour)."""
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


def failed_yade_rows(summary):
    """Asserted rows that fail in a pair of the model with YADE."""
    bad = []
    for c in summary["comparisons"]:
        if c["a"].startswith("model") and c["b"] == "YADE":
            assert c["asserted"] >= 50, c["asserted"]
            bad += [(c["a"], r["measure"], r["diff"], r["tolerance"]) for r in c["rows"] if r["ok"] is False]
    return bad


@pytest.mark.parametrize("name", sorted(SCENES))
def test_committed_result_passes(name):
    s = json.loads((ROOT / "docs" / "results" / name / "summary.json").read_text())
    assert s["scene"]["L"] == 100 and s["scene"]["mu"] == SCENES[name]["mu"]
    assert not failed_yade_rows(s)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_rerun_passes(name, tmp_path):
    from comparisons.driver import run_compare

    cfg = SCENES[name]
    s = run_compare(Scene(L=100, mu=cfg["mu"]), engines=("yade",), theta_end=20.0, out=tmp_path / name,
                    cache=os.environ.get("PAPER_CACHE", ROOT / ".cache" / "dem"), progress=False,
                    ensemble=cfg["ensemble"])
    assert not failed_yade_rows(s)
