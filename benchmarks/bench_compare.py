"""The whole comparison from an empty cache, and the split a user waits for (issue 24): the model
side's wall time (every model run the verdict uses: the reference, its variants, the perturbed
ensemble) against the DEM side's (each engine's runs one after another, the engines side by side).

    OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python benchmarks/bench_compare.py --L 100 --mu 0.1

is ``make compare L=100 MU=0.1 ENGINE=all`` (Fig. 4's scene, about two hours on a 2-core
machine) with a cache of its own that starts empty. One CSV row per run (its side, its seconds
when it ran) and one per total; the header gives the command, the machine and the load average
before and after. The target: the model side under the DEM side's wall time.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from bench_model import write_csv

HERE = Path(__file__).resolve().parent


def rows_of(summary: dict) -> list:
    """CSV rows from a comparison's summary.json: every run, then the totals."""
    rows = [dict(part="run", side=r["side"], run=r["run"], seconds=r["seconds"]) for r in summary["each_run_seconds"]]
    model = summary["model_side_seconds"]
    dem = summary["engines_seconds"]
    rows += [dict(part="total", side="model", run="model side (wall)", seconds=model),
             dict(part="total", side="dem", run="DEM side (wall, engines side by side)", seconds=dem),
             dict(part="total", side="all", run="whole comparison (wall)", seconds=summary["total_seconds"]),
             dict(part="target", side="model", run="model side under the DEM side's wall time",
                  seconds=model, met=bool(dem is not None and model < dem))]
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--L", type=int, default=100)
    ap.add_argument("--mu", type=float, default=0.1)
    ap.add_argument("--engine", default="all", help="'all' or engine names joined by commas")
    ap.add_argument("--cache", default=None, help="cache directory (default: a new temporary one, empty)")
    ap.add_argument("--out", default=str(HERE / "results"))
    ap.add_argument("--name", default=None, help="CSV name (default: bench_compare_L{L}_mu{mu})")
    a = ap.parse_args(argv)
    from comparisons.__main__ import engines_from
    from comparisons.driver import run_compare
    from linmodel import Scene

    engines = engines_from(a.engine)  # 'all' or names joined by commas, as comparisons run takes them
    load0 = " ".join(f"{v:.2f}" for v in os.getloadavg())
    with tempfile.TemporaryDirectory() as td:
        cache = Path(a.cache) if a.cache else Path(td) / "cache"
        if cache.exists() and any(cache.iterdir()):
            print(f"bench_compare: {cache} is not empty; the benchmark starts from an empty cache", file=sys.stderr)
            return 2
        summary = run_compare(Scene(L=a.L, mu=a.mu), engines=engines, out=Path(td) / "report", cache=cache)
    load1 = " ".join(f"{v:.2f}" for v in os.getloadavg())
    cmd = ("OPENBLAS_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python benchmarks/bench_compare.py " + " ".join(sys.argv[1:] if
           argv is None else argv) + f"   (load average at start {load0}, at the end {load1})")
    write_csv(Path(a.out) / f"{a.name or f'bench_compare_L{a.L}_mu{a.mu:g}'}.csv", rows_of(summary), cmd)
    return 0


if __name__ == "__main__":
    sys.exit(main())
